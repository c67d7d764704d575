"""The episode log: the time series of one episode, one row per control period.

A row holds the truth the plant knows (ball, plate, joints, contacts) and what the controller
side sent (its reference and torques); the outcome judge (`ballcatch.sim.judge`), the safety
judge (`ballcatch.sim.safety_judge`) and the episode's figures read it. `log_columns` names the
columns once; `EpisodeLog` wraps the (m, n) array with named views, so no reader counts
columns. ``log.csv`` is the array with `EpisodeLog.columns` as its header.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from ballcatch.robot.kinematics import Array

#: The columns of the log that are not per joint: before the joints' and after them.
_BEFORE_JOINTS = (
    "t",
    *(f"{quantity}{a}" for quantity in ("ball_", "ball_v", "plate_", "plate_n", "plate_v")
      for a in "xyz"),
)  # fmt: skip
_AFTER_JOINTS = (
    "ball_on_plate",
    "ball_on_floor",
    "saturated_joints",
    "ball_gap",
    "ball_offset",
    "relative_speed",
    "ball_px",
    "ball_py",
)
#: The per-joint groups, in their order: true angle, the controller's reference, torque sent.
_JOINT_GROUPS = ("q", "q_ref", "tau")


@cache
def log_columns(n_joints: int = 6) -> tuple[str, ...]:
    """The log's column names for an arm of ``n_joints`` joints.

    ``t`` s; ``ball_x..z``, ``ball_vx..vz`` the true ball (m, m/s); ``plate_x..z``,
    ``plate_nx..nz``, ``plate_vx..vz`` the plate centre, its normal and its velocity;
    ``q1..``, ``q_ref1..``, ``tau1..`` per joint (rad, rad, N m); ``ball_on_plate``,
    ``ball_on_floor`` 1.0 while MuJoCo lists that contact; ``saturated_joints`` the count of
    joints whose torque was clipped; ``ball_gap`` the ball centre's height over the plate
    surface minus r_b, ``ball_offset`` its distance from the plate axis, ``relative_speed``
    its speed relative to the plate point at its centre (m, m, m/s); ``ball_px``, ``ball_py``
    the ball centre in the plate (tool site) frame's x and y, m.
    """
    joints = tuple(f"{group}{i}" for group in _JOINT_GROUPS for i in range(1, n_joints + 1))
    return _BEFORE_JOINTS + joints + _AFTER_JOINTS


#: The columns of a six-joint arm's log (the RX90B's).
LOG_COLUMNS = log_columns(6)


@cache
def _index(columns: tuple[str, ...]) -> dict[str, int]:
    return {name: i for i, name in enumerate(columns)}


def _joints_of(width: int) -> int:
    """The joint count of a log ``width`` columns wide."""
    n, rest = divmod(width - len(_BEFORE_JOINTS) - len(_AFTER_JOINTS), len(_JOINT_GROUPS))
    if rest or n < 1:
        raise ValueError(f"log: {width} columns are no episode log's")
    return n


@dataclass(frozen=True, eq=False)
class EpisodeLog:
    """An episode's log (`log_columns`) with named views.

    Attributes:
        data: (m, len(columns)) the rows, one per control period.
        n_joints: the arm's joint count (the columns are ``log_columns(n_joints)``).

    Views are of ``data`` (slices, not copies): ``t`` (m,), ``ball_position`` (m, 3), ``q``
    (m, n_joints), ..., and ``column(name)`` for any one column. ``np.asarray(log)``,
    ``len(log)`` and ``log[...]`` act on ``data``.
    """

    data: Array
    n_joints: int

    @classmethod
    def of(cls, log: EpisodeLog | Array) -> EpisodeLog:
        """``log`` as an `EpisodeLog`: itself, or an array of rows (a single row (n,) is one
        row) whose width tells the joint count."""
        if isinstance(log, EpisodeLog):
            return log
        data = np.asarray(log, dtype=float)
        width = data.shape[-1] if data.ndim else 0
        return cls(data.reshape(-1, width), _joints_of(width))

    @property
    def columns(self) -> tuple[str, ...]:
        """The column names (`log_columns`)."""
        return log_columns(self.n_joints)

    def index(self, name: str) -> int:
        """The position of column ``name`` (KeyError naming it if there is none)."""
        try:
            return _index(self.columns)[name]
        except KeyError:
            raise KeyError(f"log: no column {name!r}") from None

    def column(self, name: str) -> Array:
        """Column ``name``, (m,)."""
        return self.data[:, self.index(name)]

    def _span(self, first: str, count: int) -> Array:
        i = self.index(first)
        return self.data[:, i : i + count]

    def __len__(self) -> int:
        return len(self.data)

    def __getitem__(self, key):
        return self.data[key]

    def __array__(self, dtype=None, copy=None):
        if copy is False and dtype not in (None, self.data.dtype):
            raise ValueError("log: the rows cannot be converted without a copy")
        if copy or (dtype is not None and dtype != self.data.dtype):
            return np.array(self.data, dtype=dtype)
        return self.data

    @property
    def shape(self) -> tuple[int, int]:
        """(m, len(columns))."""
        return self.data.shape

    def head(self, rows: int) -> EpisodeLog:
        """The log of the first ``rows`` rows (a view)."""
        return EpisodeLog(self.data[:rows], self.n_joints)

    @property
    def t(self) -> Array:
        """(m,) time, s."""
        return self.data[:, 0]

    @property
    def ball_position(self) -> Array:
        """(m, 3) the true ball centre, world frame, m."""
        return self._span("ball_x", 3)

    @property
    def ball_velocity(self) -> Array:
        """(m, 3) the true ball velocity, m/s."""
        return self._span("ball_vx", 3)

    @property
    def plate_position(self) -> Array:
        """(m, 3) the plate centre (top surface), m."""
        return self._span("plate_x", 3)

    @property
    def plate_normal(self) -> Array:
        """(m, 3) the plate's unit normal."""
        return self._span("plate_nx", 3)

    @property
    def plate_velocity(self) -> Array:
        """(m, 3) the plate centre's velocity, m/s."""
        return self._span("plate_vx", 3)

    @property
    def q(self) -> Array:
        """(m, n_joints) the true joint angles, rad."""
        return self._span("q1", self.n_joints)

    @property
    def q_ref(self) -> Array:
        """(m, n_joints) the controller's reference angles, rad."""
        return self._span("q_ref1", self.n_joints)

    @property
    def tau(self) -> Array:
        """(m, n_joints) the torques sent, N m."""
        return self._span("tau1", self.n_joints)

    @property
    def ball_on_plate(self) -> Array:
        """(m,) bool: MuJoCo lists a ball-plate contact."""
        return self.column("ball_on_plate") > 0.5

    @property
    def ball_on_floor(self) -> Array:
        """(m,) bool: MuJoCo lists a ball-floor contact."""
        return self.column("ball_on_floor") > 0.5

    @property
    def saturated_joints(self) -> Array:
        """(m,) how many joints' torques were clipped."""
        return self.column("saturated_joints")

    @property
    def ball_gap(self) -> Array:
        """(m,) the ball centre's height over the plate surface minus r_b, m."""
        return self.column("ball_gap")

    @property
    def ball_offset(self) -> Array:
        """(m,) the ball centre's distance from the plate axis, m."""
        return self.column("ball_offset")

    @property
    def relative_speed(self) -> Array:
        """(m,) the ball's speed relative to the plate point at its centre, m/s."""
        return self.column("relative_speed")

    @property
    def ball_on_plate_xy(self) -> Array:
        """(m, 2) the ball centre in the plate frame's x and y (``ball_px``, ``ball_py``), m."""
        return self._span("ball_px", 2)
