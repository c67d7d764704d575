<mujoco model="tx90 scene">
  <include file="tx90.xml"/>

  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>
  <statistic center="0.5 0.3 0.7" extent="2.0"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="150" elevation="-20" offwidth="1280" offheight="1024"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.55 0.65 0.75" rgb2="0.1 0.1 0.15"
             width="512" height="512"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.32 0.34 0.36"
             rgb2="0.26 0.28 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
              reflectance="0.1"/>
  </asset>

  <worldbody>
    <light pos="0.5 1.5 4" dir="0 -0.3 -1" directional="true"/>
    <!-- floor: touches robot (bit 2) and ball (bit 1); priority 1 so its contact parameters win -->
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane"
          contype="1" conaffinity="2" priority="1" condim="6"/>
  </worldbody>
</mujoco>
