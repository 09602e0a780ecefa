r"""What jaxcouette compiles: the traced programs kept on disk, and counting traces and compilations.

Time to a first result in a fresh process is spent turning jaxcouette's solve and fit programs into
executables: tracing the Python code into a jaxpr, lowering it to StableHLO, and compiling (or, with
the persistent compilation cache of :mod:`jaxcouette.cache`, loading) the executable. The cache
removes the compilation; :func:`stored_jit` removes the tracing and most of the lowering too:

* A program made with :func:`stored_jit` is, on concrete arguments, exported once with
  ``jax.export`` (traced and lowered) and its serialised form written next to the compilation
  cache (``<cache dir>/jaxcouette-programs/``); a later process that finds it deserialises it
  (milliseconds) instead of tracing it again. The executable then comes from the compilation cache
  as before.
* Key: jaxcouette's source code (a hash of every module of the package, so an edited checkout never
  uses a stale program), the jax/jaxlib versions, the backend, the program's name, its static
  arguments and the shapes/dtypes of its inputs. Static arguments whose ``repr`` is not stable
  across processes (a :class:`~jaxcouette.models.CustomModel`'s functions) are traced as usual.
* The same rules as the compilation cache: on only where it is (``JAXCOUETTE_CACHE_DIR=off``
  switches both off; a cache you configured yourself gets the store in its directory); files are
  written atomically (safe when processes fill the store at once); a file that cannot be read
  (corrupt, truncated, another jax) is removed and the program traced as without a store; a store
  that cannot be written is skipped. Serialisation needs the ``flatbuffers`` package (a dependency
  of jaxcouette); without it the store is off.
* It is not a numerics setting: the exported program is the same StableHLO the plain ``jax.jit``
  lowers, so the executable and every result are the same (tested bit for bit).
* Inside a trace (your ``jit``, ``grad``, ``vmap``) a stored program is the plain jitted function.

:class:`ProgramCounter` counts, in the body of a ``with`` block, the programs JAX traces, lowers
and compiles (or loads from the persistent compilation cache), from JAX's own ``jax.monitoring``
events. It is how the tests state that a call compiles nothing (e.g. a second collision-frequency
preset, another parameter choice of a fit), and how a user finds out what a first call pays for.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import pathlib
import threading
import uuid

import jax
import numpy as np

from . import cache

__all__ = ["ProgramCounter", "stored_jit", "store_status", "source_hash", "register_result"]

_EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "traces",
           "/jax/core/compile/jaxpr_to_mlir_module_duration": "lowerings",
           "/jax/core/compile/backend_compile_duration": "compiles"}


class ProgramCounter:
    """Context manager counting traces, lowerings and backend compilations in its body.

    ``with ProgramCounter() as pc: ...`` then ``pc.traces``, ``pc.lowerings``, ``pc.compiles``
    (counts) and ``pc.times`` ({"traces", "lowerings", "compiles": seconds}). A program found in
    the persistent compilation cache counts as a compile (JAX reports its retrieval as one); a call
    that reuses a program of this process counts nothing. ``pc.count`` is ``pc.compiles`` and
    ``pc.seconds`` the compile seconds (the DSMC's ``CompileCounter`` is this class).
    """

    def __init__(self):
        self.traces = self.lowerings = self.compiles = 0
        self.times = {"traces": 0.0, "lowerings": 0.0, "compiles": 0.0}

    @property
    def count(self) -> int:
        return self.compiles

    @property
    def seconds(self) -> float:
        return self.times["compiles"]

    def _listener(self, event, duration, **kwargs):
        kind = _EVENTS.get(event)
        if kind is not None:
            setattr(self, kind, getattr(self, kind) + 1)
            self.times[kind] += duration

    def __enter__(self):
        jax.monitoring.register_event_duration_secs_listener(self._listener)
        return self

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._listener)
        return False

    def __repr__(self):
        return f"ProgramCounter(traces={self.traces}, lowerings={self.lowerings}, compiles={self.compiles})"


# ----------------------------------------------------------------------------- the store
_SUBDIR = "jaxcouette-programs"
_lock = threading.Lock()
_state = {"source": None, "dir": False, "writable": True, "reason": None}


@functools.lru_cache(maxsize=1)
def source_hash() -> str:
    """SHA-256 (hex, 16 digits) of every module of the installed jaxcouette package (its ``.py``
    files, in path order): the part of a stored program's key that an edit of the code changes."""
    root = pathlib.Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _serialisation_available():
    try:
        import flatbuffers  # noqa: F401  (jax.export's serialisation format)
    except ImportError:
        return False
    return True


def _store_dir():
    """The store's directory (created), or None when it is off."""
    if _state["dir"] is not False:
        return _state["dir"]
    st = cache.configure()
    d = None
    if not _serialisation_available():
        _state["reason"] = "the flatbuffers package is not installed (jax.export serialisation)"
    elif st["dir"] is None:
        _state["reason"] = f"no compilation cache ({st['source']}: {st['reason']})"
    else:
        try:
            d = pathlib.Path(st["dir"]) / _SUBDIR
            d.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            _state["reason"] = f"{d} cannot be created ({e})"
            d = None
    _state["dir"] = d
    return d


@contextlib.contextmanager
def use_store(directory):
    """Keep stored programs in ``directory`` (a path, or None for no store) inside the ``with``
    block, e.g. a private store for a test or a read-only one shipped beside a script; the
    previous store is restored on exit."""
    with _lock:
        old = dict(_state)
        _state.update(dir=None if directory is None else pathlib.Path(directory), writable=True, reason=None)
        if directory is None:
            _state["reason"] = "switched off (programs.use_store(None))"
        else:
            _state["dir"].mkdir(parents=True, exist_ok=True)
    try:
        yield _state["dir"]
    finally:
        with _lock:
            _state.clear()
            _state.update(old)


def store_status() -> dict:
    """``{"dir": path or None, "reason": why it is off (None when on), "source": the code hash}``."""
    d = _store_dir()
    return {"dir": None if d is None else str(d), "reason": _state["reason"], "source": source_hash()}


def _stable(x) -> bool:
    r = repr(x)
    return " at 0x" not in r and "<" not in r


def _key(name, statics, avals, treedef):
    import jaxlib

    parts = [name, source_hash(), jax.__version__, jaxlib.__version__, jax.default_backend(), repr(statics), repr(treedef),
             ";".join(f"{a.dtype}{tuple(a.shape)}" for a in avals)]
    return hashlib.sha256("\x1f".join(parts).encode()).hexdigest()[:40]


def _write(path: pathlib.Path, blob: bytes):
    if not _state["writable"]:
        return
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex}.tmp")
    try:
        tmp.write_bytes(blob)
        os.replace(tmp, path)  # atomic: a reader sees the old file or the whole new one
    except OSError as e:
        _state["writable"] = False
        _state["reason"] = f"the store cannot be written ({e}); programs are traced as usual"
        try:
            tmp.unlink()
        except OSError:
            pass


def _load(path: pathlib.Path):
    try:
        blob = path.read_bytes()
    except OSError:
        return None
    try:
        return jax.export.deserialize(bytearray(blob))
    except Exception:  # noqa: BLE001 - corrupt, truncated or from another jax: remove, trace again
        try:
            path.unlink()
        except OSError:
            pass
        return None


class _Stored:
    """A ``jax.jit`` of ``fun`` with static arguments ``static_argnums``, whose traced and lowered
    form is kept in the program store (module docstring)."""

    def __init__(self, fun, static_argnums, name):
        self.fun = fun
        self.static_argnums = tuple(static_argnums)
        self.jitted = jax.jit(fun, static_argnums=self.static_argnums)
        self.__name__ = name
        self.__doc__ = fun.__doc__
        self.__wrapped__ = fun
        self._calls = {}

    def lower(self, *args, **kwargs):
        return self.jitted.lower(*args, **kwargs)

    def trace(self, *args, **kwargs):
        return self.jitted.trace(*args, **kwargs)

    def __call__(self, *args):
        if any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(args)):
            return self.jitted(*args)
        statics = tuple(args[i] for i in self.static_argnums)
        dyn = tuple(a for i, a in enumerate(args) if i not in self.static_argnums)
        leaves, treedef = jax.tree_util.tree_flatten(dyn)
        avals = [jax.ShapeDtypeStruct(np.shape(x), _dtype(x)) for x in leaves]
        mem_key = (statics, treedef, tuple((a.shape, a.dtype) for a in avals))
        call = self._calls.get(mem_key)
        if call is None:
            call = self._make(statics, dyn, treedef, avals)
            self._calls[mem_key] = call
        return call(*dyn)

    def _make(self, statics, dyn, treedef, avals):
        d = _store_dir()
        if d is None or not _stable(statics):
            return functools.partial(self._plain, statics)
        path = d / f"{self.__name__}-{_key(self.__name__, statics, avals, treedef)}.exported"
        with _lock:
            exp = _load(path)
            if exp is None:
                try:
                    specs = jax.tree_util.tree_unflatten(treedef, avals)
                    exp = jax.export.export(jax.jit(lambda *a: self._plain(statics, *a)))(*specs)
                except Exception:  # noqa: BLE001 - anything export cannot handle: the plain program
                    return functools.partial(self._plain, statics)
                try:
                    _write(path, bytes(exp.serialize()))
                except Exception:  # noqa: BLE001 - unserialisable: use it in this process only
                    pass
        def call(*a):
            return exp.call(*a)

        call.__name__ = call.__qualname__ = self.__name__  # the program's name in JAX's logs and cache
        return jax.jit(call)

    def _plain(self, statics, *dyn):
        args, it_s, it_d = [], iter(statics), iter(dyn)
        for i in range(len(statics) + len(dyn)):
            args.append(next(it_s) if i in self.static_argnums else next(it_d))
        return self.jitted(*args)


def register_result(cls):
    """Make the NamedTuple ``cls`` (a result type that stored programs return) serialisable by
    ``jax.export`` (a registration in jax's table of pytree nodes; no other effect). Returns cls."""
    try:
        jax.export.register_namedtuple_serialization(cls, serialized_name=f"{cls.__module__}.{cls.__qualname__}")
    except ValueError:  # registered already (a module reloaded)
        pass
    return cls


def _dtype(x):
    dt = getattr(x, "dtype", None)
    return np.asarray(x).dtype if dt is None else dt


def stored_jit(fun=None, *, static_argnums=(), name=None):
    """``jax.jit(fun, static_argnums=...)`` whose traced program is kept in the program store
    (module docstring): use as a decorator or call. ``name`` (default ``fun.__name__``) names the
    program in the store and in JAX's logs. Call it with positional arguments."""
    if fun is None:
        return functools.partial(stored_jit, static_argnums=static_argnums, name=name)
    nums = (static_argnums,) if isinstance(static_argnums, int) else tuple(static_argnums)
    return _Stored(fun, nums, name or fun.__name__)
