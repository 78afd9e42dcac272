"""``_borrow.borrowed``: views without reference counts read and write the caller's arrays."""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from quad_ftc_gym._borrow import borrowed


class Pair(NamedTuple):
    a: np.ndarray
    b: np.ndarray
    scale: float


@numba.njit
def _write_through(pair, c):
    pair, c = borrowed((pair, c))
    for i in range(pair.a.shape[0]):
        pair.a[i] = pair.b[i, 1] * pair.scale + c[i]
    return pair.a.sum()


def test_borrowed_views_are_the_callers_arrays():
    a = np.zeros(3)
    b = np.arange(6.0).reshape(3, 2)
    c = np.array([0.5, 0.25, 0.125])
    total = _write_through(Pair(a, b, 2.0), c)
    np.testing.assert_array_equal(a, b[:, 1] * 2.0 + c)
    assert total == a.sum()
    # strided views keep their strides
    a2 = np.zeros((3, 2))[:, 1]
    _write_through(Pair(a2, b[::-1], 1.0), c)
    np.testing.assert_array_equal(a2, b[::-1, 1] + c)
