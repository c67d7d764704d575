"""Impact tests: what the plate's mount does to a ball that meets it too fast.

The ball falls vertically onto the level plate (1.2 m high, 0.6 m in front of the base), while
the arm moves the plate down at ``plate_speed`` through the instant of contact (0: held still),
so the ball meets it with a relative normal speed, the *mismatch*, of ``impact_speed -
plate_speed``. The plate keeps its speed for `_COAST` s after the contact, then the arm brakes
it to rest. We report, per test:

* the **effective restitution**: the ball's largest normal speed relative to where a rigid plate
  would be (the arm's nominal plate point, `Robot.fk` of the true joints) at any instant it
  leaves the plate within the test, over the mismatch; 0 when it never leaves it. For the rigid
  plate this is about the ball's own c_r = 0.8 (the held arm yields little, 0.79-0.81 measured);
  for a compliant mount it is what comes back of the mismatch as a bounce;
* the contact restitution (ball against the plate itself, as `ballcatch.sim.drop_trial`
  measures it), the peak normal force on the F/T sensor (N), how far the plate was pushed in
  (m), whether it hit the bottom stop, and how many times the ball left the plate for longer
  than 25 ms within the test (bounces).

Ground truth throughout: this is an evaluation tool, not controller code. Air drag is off.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ballcatch.atomic import save_figure
from ballcatch.config import ScenarioConfig, replace
from ballcatch.control.joint_controller import JointController
from ballcatch.planning.trajectory import SampledJointTrajectory
from ballcatch.robot import DynamicsModel
from ballcatch.sim.tracking import ControlLoop
from ballcatch.sim.world import World

_GAP = 0.02  # m, the ball's lowest point above the plate when released
_COAST = 0.04  # s, the plate keeps its speed after the contact
#: m/s^2, then the arm brakes it (pushing the plate up into the ball), about as a compliant
#: catch's stop does (`ballcatch.planning.strategy.COMPLIANT_STOP_DECELERATION`)
_BRAKE = 8.0
_ACCEL = 20.0  # m/s^2, with which the plate gets up to speed before the contact
_LEAD = 0.03  # s, the plate at speed before the contact
_AIRBORNE = 0.025  # s without contact that count as a bounce
_AFTER = 0.6  # s, the test's length after the contact
#: Where the level plate starts (m): the arm can move it 0.55 m straight down from there with
#: every joint at least 0.17 rad inside its range (from the home pose joint 5 would hit its stop).
_START = np.array([0.6, 0.0, 1.2])


@dataclass(frozen=True)
class ImpactTrialResult:
    """One impact test (module docstring).

    Attributes:
        impact_speed: the ball's speed at the contact, m/s.
        plate_speed: the plate's (downward) speed at the contact as commanded, m/s.
        mismatch: the relative normal speed at the contact as it happened (the arm follows
            the commanded speed within a few per cent), m/s.
        restitution: effective restitution, relative to the arm's nominal plate point (the
            largest of every release).
        contact_restitution: ball against the plate at the first contact (0 if it never left).
        peak_force: largest normal force on the F/T sensor, N.
        travel: how far the plate was pushed in from its rest point, m (0 for a rigid plate).
        bottomed: the mount reached its bottom stop.
        bounces: times the ball left the plate for more than 25 ms.
    """

    impact_speed: float
    plate_speed: float
    mismatch: float
    restitution: float
    contact_restitution: float
    peak_force: float
    travel: float
    bottomed: bool
    bounces: int

    def as_dict(self) -> dict[str, float | int | bool]:
        return dataclasses.asdict(self)


def _plate_path(world: World, t_contact: float, speed: float, t_end: float, dt: float):
    """Joint samples moving the level plate down from _START: up to ``speed`` (m/s)
    _LEAD before t_contact, on at it for _COAST, braked to rest at _BRAKE."""
    robot = world.robot
    p_home, R_home = _START, np.eye(3)
    t = np.arange(0.0, t_end + dt / 2, dt)
    t_on = t_contact - _LEAD - speed / _ACCEL  # starts accelerating
    t_brake = t_contact + _COAST
    t_stop = t_brake + speed / _BRAKE

    def down(tt: np.ndarray) -> np.ndarray:  # distance below _START, m
        s = np.where(
            tt < t_on + speed / _ACCEL,
            0.5 * _ACCEL * np.clip(tt - t_on, 0.0, None) ** 2,
            speed**2 / (2 * _ACCEL) + speed * (tt - t_on - speed / _ACCEL),
        )
        braking = np.clip(tt, t_brake, t_stop) - t_brake
        after = speed * braking - 0.5 * _BRAKE * braking**2
        return np.where(tt > t_brake, s - speed * (tt - t_brake) + after, s)

    z = down(t)
    P = np.tile(p_home, (len(t), 1))
    P[:, 2] -= z
    R = np.tile(R_home, (len(t), 1, 1))
    # the IK branch that keeps every joint furthest inside its range all the way down
    low, high = robot.joint_limits.T
    best, best_margin = None, -np.inf
    for q_start in robot.ik(p_home, R_home):
        Q, reachable = robot.follow_path(q_start, P, R)
        if not reachable.all():
            continue
        margin = float(np.min(np.minimum(Q - low, high - Q)))
        if margin > best_margin:
            best, best_margin = Q, margin
    if best is None or best_margin <= 0.0:
        raise ValueError(f"plate_speed: {speed} m/s takes the plate out of the arm's reach")
    Q = best
    qd = np.gradient(Q, dt, axis=0)
    qdd = np.gradient(qd, dt, axis=0)
    qd[0] = qdd[0] = qd[-1] = qdd[-1] = 0.0
    return SampledJointTrajectory(t, Q, qd, qdd), Q[0]


def impact_trial(
    cfg: ScenarioConfig, impact_speed: float, plate_speed: float = 0.0
) -> ImpactTrialResult:
    """Drop the ball at ``impact_speed`` (m/s) onto the plate moving down at ``plate_speed``."""
    g = cfg.world.gravity
    if impact_speed <= np.sqrt(2 * g * _GAP):
        raise ValueError(f"impact_speed: must exceed {np.sqrt(2 * g * _GAP):.2f} m/s")
    if not 0.0 <= plate_speed < impact_speed:
        raise ValueError(
            f"plate_speed: must lie in [0, impact_speed = {impact_speed}) m/s, got {plate_speed}"
        )
    cfg = replace(cfg, world=replace(cfg.world, drag=False))
    world = World(cfg, np.random.default_rng(0))
    robot, radius = world.robot, cfg.ball.radius
    t_contact = _LEAD + plate_speed / _ACCEL + 0.05
    path, q0 = _plate_path(world, t_contact, plate_speed, t_contact + _AFTER, 0.001)
    controller = JointController(robot, DynamicsModel.from_config(robot, cfg), cfg.controller)
    controller.trajectory = path  # a test rig's path: followed as given (no range checks)
    loop = ControlLoop(world, controller)
    # released _GAP above the plate: it falls that plus the plate's way down meanwhile
    fall = _GAP
    for _ in range(20):
        v0 = np.sqrt(impact_speed**2 - 2 * g * fall)
        fall = _GAP + plate_speed * (impact_speed - v0) / g
    v0 = np.sqrt(impact_speed**2 - 2 * g * fall)
    t_release = t_contact - (impact_speed - v0) / g
    world.reset(q=q0, ball_position=[0.0, 0.0, -10.0])  # out of the way until released
    force_adr = world.model.sensor("ft_force").adr[0]
    travel_limit = cfg.robot.mount_travel
    released = False
    touching_before = False
    first: tuple[float, float] | None = None  # relative normal speeds at the first contact
    t_leave = None
    restitution: float | None = None
    contact_restitution = 0.0
    peak_force, travel, bounces, t_last_contact = 0.0, 0.0, 0, None
    gap_before = (0.0, 0.0)  # relative normal speed while last touching
    t_stop = t_contact + _AFTER
    while world.time < t_stop:
        if not released and world.time + 1e-12 >= t_release:
            p_plate = world.truth_plate_pose()[0]
            world.data.qpos[world._ball_qpos : world._ball_qpos + 3] = [
                p_plate[0], p_plate[1], p_plate[2] + radius + fall
                - plate_speed * (t_contact - world.time),
            ]  # fmt: skip
            world.data.qvel[world._ball_dof : world._ball_dof + 3] = [0.0, 0.0, -v0]
            released = True
        ball = world.truth_ball()
        p_plate = world.truth_plate_pose()[0]
        v_plate = world.truth_plate_point_velocity(ball.position - [0, 0, radius])
        relative = float(ball.velocity[2] - v_plate[2])
        q, qd = world.truth_joints()
        nominal_v = (robot.jacobian(q)[:3] @ qd)[2]
        loop.step()
        touching = "plate" in world.truth_ball_contacts()
        force = world.data.sensordata[force_adr : force_adr + 3]
        peak_force = max(peak_force, float(np.linalg.norm(force)))
        deflection = world.truth_mount_deflection()[0]
        travel = max(travel, -deflection)
        if released and touching and not touching_before:
            if first is None:
                first = (relative, 0.0)
            elif t_last_contact is not None and world.time - t_last_contact > _AIRBORNE:
                bounces += 1
        if released and touching_before and not touching:
            t_last_contact = world.time
            if first is not None:
                if t_leave is None:
                    t_leave = world.time
                    contact_restitution = abs(gap_before[1]) / abs(first[0])
                # every release counts: a soft mount may throw the ball back up later
                rebound = max(float(ball.velocity[2] - nominal_v), 0.0) / abs(first[0])
                restitution = max(restitution or 0.0, rebound)
        if touching:
            gap_before = (0.0, relative)
        touching_before = touching
    if first is None:
        raise RuntimeError("impact test: the ball never reached the plate")
    return ImpactTrialResult(
        impact_speed=float(impact_speed),
        plate_speed=float(plate_speed),
        mismatch=float(abs(first[0])),
        restitution=float(restitution or 0.0),
        contact_restitution=float(contact_restitution),
        peak_force=peak_force,
        travel=float(travel),
        bottomed=bool(cfg.robot.end_effector == "compliant" and travel >= travel_limit - 1e-4),
        bounces=int(bounces),
    )


def impact_sweep(
    cfg: ScenarioConfig,
    speeds: Sequence[float] = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0),
    mismatches: Sequence[float] = (1.0, 1.5, 2.0, 2.5),
    moving_speed: float = 3.0,
) -> list[ImpactTrialResult]:
    """The plate held still at each impact speed, then a ball at ``moving_speed`` meeting a
    plate that moves down so that each mismatch remains."""
    results = [impact_trial(cfg, v) for v in speeds]
    results += [impact_trial(cfg, moving_speed, moving_speed - d) for d in mismatches]
    return results


def plot_impact(results: dict[str, list[ImpactTrialResult]], path) -> None:
    """Effective restitution, peak force and plate travel against the mismatch, one colour per
    end effector (``results`` by label); circles: plate held, squares: plate moving down."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    quantities = (
        ("restitution", "effective restitution", 1.0),
        ("peak_force", "peak force on the F/T sensor [N]", 1.0),
        ("travel", "plate pushed in [mm]", 1000.0),
    )
    for colour, (label, rows) in zip(plt.rcParams["axes.prop_cycle"].by_key()["color"],
                                     results.items(), strict=False):  # fmt: skip
        for moving, marker in ((False, "o"), (True, "s")):
            mine = sorted(
                (r for r in rows if (r.plate_speed > 0) == moving), key=lambda r: r.mismatch
            )
            if not mine:
                continue
            x = [r.mismatch for r in mine]
            for ax, (name, _, scale) in zip(axes, quantities, strict=True):
                ax.plot(x, [scale * getattr(r, name) for r in mine], marker=marker, color=colour,
                        linestyle="-" if not moving else ":",
                        label=f"{label}, plate {'moving' if moving else 'held'}")  # fmt: skip
    for ax, (_, title, _) in zip(axes, quantities, strict=True):
        ax.set_xlabel("relative normal speed at contact [m/s]")
        ax.set_ylabel(title)
        ax.grid(alpha=0.3)
    axes[0].axhline(0.2, color="grey", linewidth=0.8, linestyle="--")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
