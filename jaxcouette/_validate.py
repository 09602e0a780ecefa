"""Input validation: the one helper behind every public entry point (theory, fit, DSMC, CLI).

* :func:`check_real` — array-like numeric input of the theory functions. Always (also on JAX
  tracers, whose dtype is known at trace time): the input must be real numbers (Python int/float,
  numpy/jax arrays of integer or floating dtype; strings, ``None``, booleans, complex numbers and
  objects are refused) and float64 (see :mod:`jaxcouette._config`). On concrete values also: finite
  and inside the allowed range. Inside ``jit``/``vmap`` the values cannot be inspected; there the
  documented NaN policy applies (invalid values give NaN outputs and a ``result`` code).
* :func:`scalar` — a Python scalar setting (particle numbers, steps, a wall speed, a tolerance).
* :func:`choice` — one of a fixed set of strings.

Every error is a ``ValueError`` whose message names the parameter, the allowed range, and the value
as the user wrote it (``got 0``, not ``got np.float64(0.0)``).
"""
from __future__ import annotations

import math
import numbers

import numpy as np

from ._config import check_float64, is_concrete

__all__ = ["show", "check_real", "scalar", "choice", "describe_range"]


def show(x) -> str:
    """The value as the user wrote it: Python scalars by ``repr``, numpy/jax scalars as the Python
    number they hold, arrays by their shape."""
    if isinstance(x, np.generic):
        return repr(x.item())
    if x is None or isinstance(x, (bool, int, float, complex, str, bytes)):
        return repr(x)
    try:
        a = np.asarray(x)
    except Exception:  # noqa: BLE001 - anything unconvertible is shown by repr
        return repr(x)
    if a.ndim == 0 and a.dtype.kind in "biufc":
        return repr(a.item())
    if a.dtype.kind in "biufc":
        return f"an array of shape {a.shape}"
    return repr(x)


def describe_range(lo=None, hi=None, lo_open=False, hi_open=False) -> str:
    lb = "(" if lo_open or lo is None else "["
    rb = ")" if hi_open or hi is None else "]"
    return f"{lb}{'-inf' if lo is None else format(lo, 'g')}, {'inf' if hi is None else format(hi, 'g')}{rb}"


def _numeric_kind(x):
    """dtype kind of ``x`` without converting strings to numbers (np.asarray('1.0', float) would)."""
    if isinstance(x, bool):
        return "b"
    if isinstance(x, numbers.Integral):
        return "i"
    if isinstance(x, numbers.Real):
        return "f"
    dt = getattr(x, "dtype", None)
    if dt is None:
        try:
            dt = np.asarray(x).dtype
        except Exception:  # noqa: BLE001
            return "O"
    return np.dtype(dt).kind


def check_real(name, x, lo=None, hi=None, *, lo_open=False, hi_open=False, required=True, values=True):
    """Validate the numeric input ``x`` of parameter ``name`` (see the module docstring).

    ``values=False`` checks only the type (a call with ``errors="nan"`` that maps bad values to NaN
    and a result code instead of raising). Returns ``x`` unchanged; ``None`` is returned as is when
    ``required`` is False.
    """
    if x is None:
        if required:
            raise ValueError(f"{name} is required (a real number or an array of real numbers)")
        return None
    kind = _numeric_kind(x)
    if kind not in "iuf":
        what = {"b": "a boolean", "c": "a complex number"}.get(kind, f"{type(x).__name__} {show(x)}")
        raise ValueError(f"{name} must be a real number or an array of real numbers, got {what}"
                         + (f" {show(x)}" if kind in "bc" else ""))
    check_float64(x, names=(name,))
    if not values or not is_concrete(x):
        return x
    v = np.asarray(x, dtype=float)
    if v.size == 0:
        return x
    finite = np.isfinite(v)
    if not np.all(finite):
        raise ValueError(f"{name} must be finite, got {_first(x, v, ~finite)}")
    bad = np.zeros(v.shape, bool)
    if lo is not None:
        bad |= (v <= lo) if lo_open else (v < lo)
    if hi is not None:
        bad |= (v >= hi) if hi_open else (v > hi)
    if np.any(bad):
        raise ValueError(f"{name} must lie in {describe_range(lo, hi, lo_open, hi_open)}, got {_first(x, v, bad)}")
    return x


def _first(x, v, bad):
    if v.ndim == 0:
        return show(x)
    idx = tuple(int(i) for i in np.argwhere(bad)[0])
    return f"{v[idx].item()!r} (at index {idx[0] if len(idx) == 1 else idx})"


def scalar(name, x, lo=None, hi=None, *, lo_open=False, hi_open=False, integer=False):
    """A Python scalar setting: returns ``int`` (``integer=True``) or ``float``; refuses booleans,
    strings, arrays with more than one element, non-integers where an integer is needed, non-finite
    values and values outside the range, naming ``name``."""
    kind = "an integer" if integer else "a real number"
    if isinstance(x, bool) or isinstance(x, (str, bytes)) or x is None:
        raise ValueError(f"{name} must be {kind}, got {show(x)}")
    if not isinstance(x, numbers.Number):
        a = np.asarray(x) if hasattr(x, "dtype") or hasattr(x, "__array__") else None
        if a is None or a.ndim != 0 or a.dtype.kind not in "iuf":
            raise ValueError(f"{name} must be {kind}, got {show(x)}")
        x = a.item()
    if integer:
        if isinstance(x, numbers.Integral):
            x = int(x)
        else:
            raise ValueError(f"{name} must be an integer, got {show(x)}")
    else:
        if not isinstance(x, numbers.Real):
            raise ValueError(f"{name} must be a real number, got {show(x)}")
        x = float(x)
        if not math.isfinite(x):
            raise ValueError(f"{name} must be finite, got {show(x)}")
    bad = (lo is not None and (x <= lo if lo_open else x < lo)) or (
        hi is not None and (x >= hi if hi_open else x > hi))
    if bad:
        raise ValueError(f"{name} must lie in {describe_range(lo, hi, lo_open, hi_open)}, got {show(x)}")
    return x


def choice(name, x, options):
    """``x`` must be one of ``options`` (strings)."""
    if not isinstance(x, str) or x not in options:
        raise ValueError(f"{name} must be one of {', '.join(repr(o) for o in options)}; got {show(x)}")
    return x
