<!--
  TX90-class six-axis industrial arm with a 6-axis force/torque sensor and a circular plate.
  Nominal geometry, ranges and speed limits: Staubli TX90 data; inertial parameters, torque
  limits, damping, friction and armature are estimates. README.md in this folder gives the source
  or the derivation of every number. Kinematic structure (shoulder offset a1, lateral offset
  between joints 2 and 3, spherical wrist):
    joint1  z   at the base              (turret)
    joint2  y   0.478 m above the base, 0.05 m forward (+x) of joint 1  (shoulder)
    joint3  y   0.425 m along the arm, 0.05 m to the side (+y)           (elbow)
    joint4  z   along the forearm
    joint5  y   at the wrist centre, 0.425 m from the elbow
    joint6  z   at the wrist centre; flange 0.100 m further
  At q = 0 the arm points straight up and the plate normal is +z.
-->
<mujoco model="tx90">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="tx90">
      <joint type="hinge" armature="0.1" damping="1" frictionloss="1"/>
      <motor ctrllimited="true"/>
      <default class="visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0" rgba="0.95 0.8 0.1 1"/>
      </default>
      <default class="collision">
        <!-- robot geoms touch the floor and the ball, never each other (bitmask: robot 2/1) -->
        <geom type="capsule" contype="2" conaffinity="1" group="3" density="0"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="tx90">
      <geom class="visual" type="cylinder" size="0.16 0.1" pos="0 0 0.1" rgba="0.3 0.3 0.3 1"/>
      <geom class="collision" type="cylinder" size="0.16 0.1" pos="0 0 0.1"/>

      <body name="link1">
        <inertial pos="0.02 0 0.34" mass="27" diaginertia="0.2905 0.2905 0.2282"/>
        <joint name="joint1" axis="0 0 1" range="-3.141500 3.141500"
               armature="0.8" damping="8" frictionloss="6"/>
        <!-- turret, and the shoulder housing around joint 2 -->
        <geom class="visual" type="cylinder" size="0.13 0.12" pos="0 0 0.32"/>
        <geom class="collision" type="cylinder" size="0.13 0.12" pos="0 0 0.32"/>
        <geom class="visual" type="cylinder" size="0.09 0.08" pos="0.05 0 0.478" zaxis="0 1 0"/>
        <geom class="collision" type="cylinder" size="0.09 0.08" pos="0.05 0 0.478" zaxis="0 1 0"/>

        <body name="link2" pos="0.05 0 0.478">
          <inertial pos="0 0.025 0.2" mass="21" diaginertia="0.3497 0.3497 0.0672"/>
          <joint name="joint2" axis="0 1 0" range="-2.268928 2.574361"
                 armature="0.8" damping="10" frictionloss="8"/>
          <!-- arm: from joint 2 to joint 3, across the 0.05 m lateral offset -->
          <geom class="visual" fromto="0 0 0 0 0.05 0.425" size="0.08"/>
          <geom class="collision" fromto="0 0 0 0 0.05 0.425" size="0.08"/>

          <body name="link3" pos="0 0.05 0.425">
            <inertial pos="0 0 0.08" mass="12" diaginertia="0.0547 0.0547 0.0294"/>
            <joint name="joint3" axis="0 1 0" range="-2.530727 2.530727"
                   armature="0.4" damping="4" frictionloss="4"/>
            <geom class="visual" fromto="0 0 0 0 0 0.2" size="0.07"/>
            <geom class="collision" fromto="0 0 0 0 0 0.2" size="0.07"/>

            <body name="link4" pos="0 0 0.2">
              <inertial pos="0 0 0.11" mass="5.5" diaginertia="0.02664 0.02664 0.006875"/>
              <joint name="joint4" axis="0 0 1" range="-4.712389 4.712389"
                     armature="0.1" damping="1" frictionloss="1"/>
              <geom class="visual" fromto="0 0 0 0 0 0.17" size="0.05"/>
              <geom class="collision" fromto="0 0 0 0 0 0.17" size="0.05"/>

              <body name="link5" pos="0 0 0.225">
                <inertial pos="0 0 0.02" mass="2.5" diaginertia="0.0036 0.0036 0.0036"/>
                <joint name="joint5" axis="0 1 0" range="-2.007129 2.443461"
                       armature="0.1" damping="1" frictionloss="1"/>
                <geom class="visual" type="sphere" size="0.06"/>
                <geom class="collision" type="sphere" size="0.06"/>

                <body name="link6">
                  <!-- flange (0.06..0.10 m) plus the F/T sensor's fixed half (0.10..0.135 m) -->
                  <inertial pos="0 0 0.0975" mass="0.8" diaginertia="0.000695 0.000695 0.00064"/>
                  <joint name="joint6" axis="0 0 1" range="-4.712389 4.712389"
                         armature="0.04" damping="0.5" frictionloss="0.5"/>
                  <geom class="visual" type="cylinder" size="0.035 0.02" pos="0 0 0.08"
                        rgba="0.5 0.5 0.5 1"/>
                  <geom class="visual" type="cylinder" size="0.04 0.0175" pos="0 0 0.1175"
                        rgba="0.2 0.2 0.25 1"/>
                  <geom class="collision" type="cylinder" size="0.04 0.0375" pos="0 0 0.0975"/>

                  <!-- plate, mounted on the F/T sensor's measuring face 0.135 m from the wrist centre -->
                  <body name="plate" pos="0 0 0.135">
                    <inertial pos="0 0 0.0025" mass="1.2" diaginertia="0.00867 0.00867 0.01734"/>
                    <site name="ft_sensor" size="0.01" rgba="1 0 0 1" group="4"/>
                    <geom name="plate_visual" class="visual" type="cylinder" size="0.17 0.0025"
                          pos="0 0 0.0025" rgba="0.75 0.78 0.8 1"/>
                    <geom name="plate" class="collision" type="cylinder" size="0.17 0.0025"
                          pos="0 0 0.0025" priority="1" condim="6"/>
                    <!-- plate-centre frame on the top surface; its z axis is the plate normal -->
                    <site name="plate_centre" pos="0 0 0.005" size="0.01" rgba="0 1 0 1" group="4"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- direct-drive torque at the joint output; ctrlrange = estimated peak torque, N m -->
    <motor class="tx90" name="joint1" joint="joint1" ctrlrange="-550 550"/>
    <motor class="tx90" name="joint2" joint="joint2" ctrlrange="-700 700"/>
    <motor class="tx90" name="joint3" joint="joint3" ctrlrange="-300 300"/>
    <motor class="tx90" name="joint4" joint="joint4" ctrlrange="-60 60"/>
    <motor class="tx90" name="joint5" joint="joint5" ctrlrange="-50 50"/>
    <motor class="tx90" name="joint6" joint="joint6" ctrlrange="-25 25"/>
  </actuator>

  <sensor>
    <jointpos name="q1" joint="joint1"/>
    <jointpos name="q2" joint="joint2"/>
    <jointpos name="q3" joint="joint3"/>
    <jointpos name="q4" joint="joint4"/>
    <jointpos name="q5" joint="joint5"/>
    <jointpos name="q6" joint="joint6"/>
    <jointvel name="qd1" joint="joint1"/>
    <jointvel name="qd2" joint="joint2"/>
    <jointvel name="qd3" joint="joint3"/>
    <jointvel name="qd4" joint="joint4"/>
    <jointvel name="qd5" joint="joint5"/>
    <jointvel name="qd6" joint="joint6"/>
    <force name="ft_force" site="ft_sensor"/>
    <torque name="ft_torque" site="ft_sensor"/>
  </sensor>

  <custom>
    <!-- nominal TX90 joint speed limits 400, 350, 410, 540, 475, 760 deg/s, in rad/s -->
    <numeric name="velocity_limits" data="6.981317 6.108652 7.155850 9.424778 8.290314 13.264502"/>
  </custom>

  <keyframe>
    <!-- home pose: plate level, 0.58 m in front of the base, 0.91 m high -->
    <key name="home" qpos="0 0.3 1.55 0 -1.85 0"/>
    <!-- catching pose: plate centre at (0.5, 0.2, 0.9) m, normal tilted 45 deg towards the
         thrower (+y); every joint within 75 % of its range (w_j = 1), w_d = 0.79 -->
    <key name="ready" qpos="0.101 0.105 1.703 2.357 1.667 2.903"/>
  </keyframe>
</mujoco>
