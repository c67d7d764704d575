"""Ball measurements: what perception hands to estimation (and sends over the TCP link)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class BallMeasurement:
    """One triangulated ball position.

    Attributes:
        seq: frame number of the stereo pair (increasing; gaps are dropped frames).
        t_capture: time the images were exposed, s since release (the camera clock).
        t_arrival: time the measurement reached the controller, s (t_capture + latency).
        position: (3,) ball centre, m, world frame (camera-1 frame without a registration).
        quality: in [0, 1]: 1 for a clean round blob in both images, lower for small, ragged or
            poorly matching blobs (see `ballcatch.perception.stereo`).
    """

    seq: int
    t_capture: float
    t_arrival: float
    position: Array
    quality: float

    def __post_init__(self) -> None:
        position = np.asarray(self.position, dtype=float)
        # math.isfinite on the floats: np.isfinite's answers at a fraction of its per-call cost
        if position.shape != (3,) or not all(map(math.isfinite, position.tolist())):
            raise ValueError(f"position: expected 3 finite numbers, got {self.position!r}")
        if not (math.isfinite(self.t_capture) and math.isfinite(self.t_arrival)):
            raise ValueError("t_capture, t_arrival: must be finite")
        if not 0.0 <= self.quality <= 1.0:
            raise ValueError(f"quality: must be in [0, 1], got {self.quality}")
        object.__setattr__(self, "position", position)
