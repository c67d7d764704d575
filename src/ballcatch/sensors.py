"""What the controller side may see of the plant: encoders and the force/torque sensor.

This is one side of the wall between plant and controller: `RobotSensors` is the only value the
plant hands to the controller (camera data arrive through ``ballcatch.perception``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RobotSensors:
    """One reading of the robot's own sensors.

    Attributes:
        t: time of the reading, s since release.
        q: (6,) joint encoder positions, rad.
        qd: (6,) joint velocities, rad/s.
        force: (3,) F/T sensor force in the sensor frame, N: the force the flange side exerts
            on the plate side (MuJoCo's ``force`` sensor); a level plate at rest reads
            +m_plate g along z.
        torque: (3,) F/T sensor torque in the sensor frame, about the sensor origin, N m.
    """

    t: float
    q: Array
    qd: Array
    force: Array
    torque: Array
