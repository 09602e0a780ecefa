"""Provenance of results: the one place that records versions, machine and time.

Every file jaxcouette writes (DSMC results and checkpoints, CLI outputs, figures, benchmark tables)
carries :func:`run_metadata` so that a number can be traced back to the code and machine that made it.
"""
from __future__ import annotations

import dataclasses
import math
import os
import platform
import sys
import time

__all__ = ["versions", "machine", "run_metadata", "machine_line", "jsonable"]


def versions() -> dict:
    """Versions of jaxcouette, jax, jaxlib, numpy, optax and Python."""
    import jax
    import numpy

    out = {"jaxcouette": _own_version(), "jax": jax.__version__}
    try:
        import jaxlib

        out["jaxlib"] = jaxlib.__version__
    except Exception:  # noqa: BLE001
        out["jaxlib"] = "unknown"
    out["numpy"] = numpy.__version__
    try:
        import optax

        out["optax"] = optax.__version__
    except Exception:  # noqa: BLE001
        out["optax"] = "unknown"
    out["python"] = sys.version.split()[0]
    return out


def _own_version():
    from ._version import __version__

    return __version__


def machine() -> dict:
    """Platform, CPU count and the JAX backend with its devices."""
    import jax

    try:
        devs = jax.devices()
        dev = f"{len(devs)} x {devs[0].device_kind}" if devs else "none"
    except Exception:  # noqa: BLE001
        dev = "unknown"
    return {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(), "backend": jax.default_backend(), "devices": dev,
            "x64": bool(jax.config.jax_enable_x64)}


def run_metadata(**settings) -> dict:
    """``{"settings": settings, "versions": ..., "machine": ..., "time": ISO-8601}``."""
    return {"settings": settings, "versions": versions(), "machine": machine(),
            "time": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def machine_line() -> str:
    """One line naming the machine, for printed benchmark tables."""
    m, v = machine(), versions()
    return (f"{m['platform']} | {m['processor']} | {m['cpus']} CPUs | jax {v['jax']} ({m['backend']}: "
            f"{m['devices']}) | jaxcouette {v['jaxcouette']} | x64={m['x64']}")


def jsonable(x):
    """Results (dicts, NamedTuples, dataclasses, arrays, numpy scalars) as JSON-able Python objects;
    non-finite floats become the strings "nan", "inf", "-inf"."""
    import numpy as np

    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if hasattr(x, "_asdict"):
        return jsonable(x._asdict())
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return jsonable({f.name: getattr(x, f.name) for f in dataclasses.fields(x)})
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (str, bool)) or x is None:
        return x
    if isinstance(x, int) and not isinstance(x, np.generic):
        return x
    if isinstance(x, float) and not isinstance(x, np.generic):
        return x if math.isfinite(x) else str(x)
    try:
        a = np.asarray(x)
    except Exception:  # noqa: BLE001
        return str(x)
    if a.dtype.kind in "fc" and a.ndim == 0:
        return jsonable(float(a))
    if a.dtype.kind in "iub" and a.ndim == 0:
        return a.item()
    if a.dtype.kind in "fiub":
        return [jsonable(v) for v in a.tolist()]
    return str(x)
