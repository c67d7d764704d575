"""Arithmetic on single 3-vectors for the 1 kHz loop, without numpy's generic machinery.

numpy's ``cross`` on two (3,) arrays costs about 10 µs (axis handling, broadcasting); the same
products and differences written out cost about 1 µs and give the same bits (IEEE multiplies and
subtractions, rounded one at a time in both). Batched math stays with numpy.
"""

from __future__ import annotations

import numpy as np

from ballcatch.robot.kinematics import Array


def cross(a: Array, b: Array) -> Array:
    """a x b of two 3-vectors (3,), as ``np.cross(a, b)`` computes it."""
    a0, a1, a2 = a[0], a[1], a[2]
    b0, b1, b2 = b[0], b[1], b[2]
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], dtype=float)
