"""Input validation for the non-jitted entry points.

Inside ``jit``/``vmap`` the inputs are tracers and cannot be inspected: there the documented NaN
policy applies instead (invalid inputs propagate to NaN outputs with ``converged = False``).
"""
from __future__ import annotations

import numpy as np

from ._config import is_concrete


def _values(x):
    return np.asarray(x, dtype=float)


def check_finite(name, x):
    if x is None or not is_concrete(x):
        return
    v = _values(x)
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {v if v.size < 8 else 'an array with non-finite entries'}")


def check_range(name, x, lo=None, hi=None, *, lo_open=False, hi_open=False):
    """Raise ``ValueError`` naming ``name`` unless every entry of ``x`` lies in the range."""
    if x is None or not is_concrete(x):
        return
    check_finite(name, x)
    v = _values(x)
    bad = np.zeros(v.shape, bool)
    if lo is not None:
        bad |= (v <= lo) if lo_open else (v < lo)
    if hi is not None:
        bad |= (v >= hi) if hi_open else (v > hi)
    if np.any(bad):
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        rng = f"{lb}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{rb}"
        first = v[bad].ravel()[0]
        raise ValueError(f"{name} must lie in {rng}, got {first!r}")
