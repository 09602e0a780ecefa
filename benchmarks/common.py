"""The one timing and output helper of the benchmarks (imported as ``common`` by the scripts in
this directory, which Python puts on ``sys.path`` when a script runs).

* :func:`timed` — compile+first call, and the best of ``repeats`` steady calls, of a JAX function
  (results blocked until ready);
* :func:`timed_py` — mean seconds per item of a plain Python function over a list of inputs;
* :func:`write_rows` — a list of dicts as CSV with a JSON sidecar of settings, versions, machine;
* :data:`MACHINE` — one line naming the machine, printed at the top of every table.

Importing it also puts ``tests/references`` on ``sys.path``: ``import reference`` (after ``import
common``) is the independent mpmath/SciPy implementation of tests/references/reference.py, which is
not part of the package.
"""
from __future__ import annotations

import csv
import json
import math
import pathlib
import sys
import time
from typing import NamedTuple

import jax

from jaxcouette.metadata import jsonable, machine_line, run_metadata

__all__ = ["Timing", "timed", "timed_py", "write_rows", "machine_line", "REFERENCES"]

#: the directory of the independent references (``import reference`` after ``import common``)
REFERENCES = pathlib.Path(__file__).resolve().parents[1] / "tests" / "references"
if str(REFERENCES) not in sys.path:
    sys.path.insert(0, str(REFERENCES))


class Timing(NamedTuple):
    """first: seconds of the first call (tracing + compilation + one run); steady: best of the
    repeats; compile: first − steady (>= 0)."""

    first: float
    steady: float
    compile: float


def timed(fn, *args, repeats=3, aot=False) -> Timing:
    """Time ``fn(*args)``. With ``aot=True`` (``fn`` jitted) compilation is measured on its own by
    ``fn.lower(*args).compile()`` and ``compile`` is that time; otherwise it is first − steady."""
    t0 = time.perf_counter()
    if aot:
        fn = fn.lower(*args).compile()
        t_compile = time.perf_counter() - t0
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return Timing(first, best, t_compile if aot else max(first - best, 0.0))


def timed_py(fn, xs):
    """(seconds per item, outputs) of ``fn`` applied to every element of ``xs`` (as floats)."""
    t0 = time.perf_counter()
    out = [fn(float(x)) for x in xs]
    return (time.perf_counter() - t0) / max(len(xs), 1), out


def write_rows(rows, path, **settings):
    """CSV of ``rows`` (dicts; the union of keys, in first-seen order) + ``<stem>.json`` with
    ``settings`` and :func:`jaxcouette.metadata.run_metadata`. Returns the CSV path."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in keys})
    path.with_suffix(".json").write_text(json.dumps(jsonable(run_metadata(**settings)), indent=2))
    return path


MACHINE = None


def machine():
    """:func:`jaxcouette.metadata.machine_line` (cached)."""
    global MACHINE
    if MACHINE is None:
        MACHINE = machine_line()
    return MACHINE
