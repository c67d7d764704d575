"""The 1 kHz loop's 3-vector arithmetic gives numpy's bits."""

from __future__ import annotations

import numpy as np

from ballcatch.vector3 import cross


def test_cross_is_numpys_cross_to_the_last_bit():
    rng = np.random.default_rng(0)
    for scale in (1e-9, 1.0, 1e6):
        a, b = rng.normal(0.0, scale, (2, 2000, 3))
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(cross(x, y), np.cross(x, y))
    assert np.array_equal(cross([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0])
