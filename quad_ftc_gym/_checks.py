"""Checks of what users pass in, shared where the same kind of value enters in several places
(STYLE principle 11: validate where input enters, name the bad value and the fix)."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["bool_mask", "is_whole", "real_array"]


def is_whole(value: Any, minimum: int = 1) -> bool:
    """Whether ``value`` is a whole number (a Python or numpy integer, not a bool) >= ``minimum``."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool) and bool(value >= minimum)


def real_array(value: Any, what: str) -> np.ndarray:
    """``value`` as an array of real numbers (integer or float), else a TypeError naming ``what``:
    numpy would take a complex array's real part with only a warning, and a bool, string or object
    array is no number a kernel can read."""
    a = np.asarray(value)
    if a.dtype.kind not in "iuf":
        hint = "; pass the real part explicitly if that is what is meant" if a.dtype.kind == "c" else ""
        raise TypeError(f"{what} must be real numbers (a float or integer array), got dtype {a.dtype}{hint}")
    return a


def bool_mask(value: Any, n: int, what: str = "mask") -> np.ndarray:
    """``value`` as a C-contiguous bool array of shape (n,), one flag per env or episode. Integer
    0/1 flags are taken as bools; anything else raises: a compiled kernel would read past a short
    mask's end, and another dtype or layout would compile it again."""
    m = np.asarray(value)
    if m.dtype != np.bool_:
        if m.dtype.kind not in "iu" or not np.isin(m, (0, 1)).all():
            raise TypeError(f"{what} must be a bool array of shape ({n},), one flag per env, got dtype {m.dtype}")
        m = m.astype(np.bool_)
    if m.shape != (n,):
        raise ValueError(f"{what} must have shape ({n},), one flag per env, got {m.shape}")
    return m if m.flags.c_contiguous else np.ascontiguousarray(m)
