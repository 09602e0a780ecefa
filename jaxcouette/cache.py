r"""Persistent compilation cache: compiled programs are kept on disk between processes.

Almost all of the time to a first result of a fresh process is XLA compiling jaxcouette's solve
programs; the compiled programs do not change between runs. jaxcouette therefore points JAX's
persistent compilation cache (``jax_compilation_cache_dir``) at a per-user directory, so that the
second process loads them instead of compiling them again.

* Where: ``$JAXCOUETTE_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/jaxcouette``, else
  ``~/.cache/jaxcouette``. ``JAXCOUETTE_CACHE_DIR=off`` disables it.
* When: lazily, at the first jaxcouette entry point that compiles (:func:`configure` is called by
  the solvers, the F functions, the critical point and the CLI) — never at import.
* Only if the user has not configured a JAX cache already (``jax_compilation_cache_dir`` set by
  ``jax.config.update``, ``JAX_COMPILATION_CACHE_DIR`` or a call to
  ``jax.experimental.compilation_cache.compilation_cache.set_cache_dir``): then that one is used
  and nothing is changed.
* Entries are cached whatever their compile time (``jax_persistent_cache_min_compile_time_secs``
  is lowered to 0 together with the directory, unless the user changed it).

Why this is not a numerics flag (unlike ``jax_enable_x64``, which jaxcouette never flips): the
persistent cache stores the executable XLA would compile anyway, keyed by a hash of the program,
the compile options, the backend and the jax/jaxlib versions; a hit returns that same executable,
so no result of any program — jaxcouette's or the user's — changes, only the time to the first one.

Failures never break a solve: a directory that cannot be created or written, or a disk with less
than 64 MiB free, leaves the cache off (one warning); an entry that cannot be read (corrupt,
truncated, or half-written by a second process filling the cache at the same time) or written is
recompiled as without a cache. For the cache it set up, jaxcouette turns JAX's per-entry warnings
about such entries into at most one warning per process, removes the unreadable entries it finds
(at its next compiling call), and after a failed write switches its cache off for the rest of the
process. (JAX itself catches every cache error
and compiles instead; this module only bounds the noise and heals the directory.)
"""
from __future__ import annotations

import contextlib
import os
import pathlib
import re
import shutil
import uuid
import warnings
import zlib

__all__ = ["ENV", "configure", "status", "guard", "default_dir", "CacheStatus"]

ENV = "JAXCOUETTE_CACHE_DIR"
MIN_FREE_BYTES = 64 * 2**20
# JAX's warnings for entries it could not read or write (jax/_src/compiler.py)
_JAX_CACHE_WARNING = re.compile(r"Error (reading|writing) persistent compilation cache")

_state = {"done": False, "dir": None, "source": None, "warned": False, "reason": None, "healed": False}


class CacheStatus(dict):
    """``{"dir": path or None, "source": "jaxcouette" | "user" | "off" | "unusable", "reason": str}``."""


def default_dir() -> pathlib.Path:
    """``$XDG_CACHE_HOME/jaxcouette`` or ``~/.cache/jaxcouette``."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "jaxcouette"


def _warn_once(msg):
    if not _state["warned"]:
        _state["warned"] = True
        warnings.warn(f"jaxcouette compilation cache: {msg}", RuntimeWarning, stacklevel=3)


def _usable(path: pathlib.Path):
    """None if ``path`` can hold cache entries, else the reason."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}-{uuid.uuid4().hex}"
        probe.write_bytes(b"jaxcouette")
        probe.unlink()
    except OSError as e:
        return f"{path} is not writable ({type(e).__name__}: {e})"
    try:
        free = shutil.disk_usage(path).free
    except OSError as e:
        return f"{path}: cannot read the free space ({e})"
    if free < MIN_FREE_BYTES:
        return f"{path}: only {free / 2**20:.0f} MiB free"
    return None


def configure():
    """Point JAX's persistent compilation cache at jaxcouette's directory (once per process).

    Does nothing when the user configured a JAX cache, when ``JAXCOUETTE_CACHE_DIR=off``, or after
    the first call. Returns :func:`status`.
    """
    if _state["done"]:
        return status()
    _state["done"] = True
    import jax

    if jax.config.jax_compilation_cache_dir:
        _state.update(dir=jax.config.jax_compilation_cache_dir, source="user")
        return status()
    env = os.environ.get(ENV, "").strip()
    if env.lower() == "off":
        _state.update(source="off", reason=f"{ENV}=off")
        return status()
    path = pathlib.Path(env).expanduser() if env else default_dir()
    reason = _usable(path)
    if reason is not None:
        _state.update(source="unusable", reason=reason)
        _warn_once(reason + "; compiling without a cache")
        return status()
    jax.config.update("jax_compilation_cache_dir", str(path))
    # JAX warns once per entry it cannot read or write; for the cache jaxcouette set up those are
    # folded into one warning of its own (see guard); outside guarded calls they are dropped (JAX
    # compiles as without a cache either way)
    warnings.filterwarnings("ignore", message=_JAX_CACHE_WARNING.pattern)
    if jax.config.jax_persistent_cache_min_compile_time_secs == 1.0:  # JAX's default: not the user's choice
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    _state.update(dir=str(path), source="jaxcouette")
    return status()


def status() -> CacheStatus:
    """Where compiled programs are cached in this process (see :class:`CacheStatus`)."""
    return CacheStatus(dir=_state["dir"], source=_state["source"], reason=_state["reason"])


def _disable(reason):
    """Switch jaxcouette's cache off for the rest of the process (only a cache jaxcouette set)."""
    if _state["source"] != "jaxcouette":
        return
    import jax
    from jax.experimental.compilation_cache import compilation_cache as cc

    jax.config.update("jax_compilation_cache_dir", None)
    cc.reset_cache()
    _state.update(dir=None, source="unusable", reason=reason)


def _heal(path):
    """Remove entries of ``path`` that do not decompress (corrupt, truncated, half-written)."""
    removed = 0
    for f in pathlib.Path(path).glob("*-cache"):
        try:
            data = f.read_bytes()
            _decompress(data)
        except Exception:  # noqa: BLE001 - anything unreadable goes
            with contextlib.suppress(OSError):
                f.unlink()
                removed += 1
    return removed


def _decompress(data):
    try:
        return zlib.decompress(data)
    except zlib.error:
        try:
            import zstandard  # JAX uses zstd when it is installed

            return zstandard.ZstdDecompressor().decompress(data)
        except ImportError:
            raise
        except Exception:  # noqa: BLE001
            raise zlib.error("neither zlib nor zstd")


@contextlib.contextmanager
def guard():
    """Run compiling code with JAX's cache warnings collapsed into at most one per process.

    A read error heals the directory (unreadable entries are removed; the program was compiled
    anyway); a write error switches jaxcouette's cache off for the process. Other warnings pass
    through unchanged.
    """
    configure()
    if _state["source"] not in ("jaxcouette", "unusable"):
        yield
        return
    with warnings.catch_warnings(record=True) as caught:
        warnings.filterwarnings("always", message=_JAX_CACHE_WARNING.pattern)
        yield
    for w in caught:
        text = str(w.message)
        m = _JAX_CACHE_WARNING.search(text)
        if m is None:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
            continue
        if _state["source"] == "jaxcouette":
            path = _state["dir"]
            if m.group(1) == "reading":
                if not _state["healed"]:
                    _state["healed"] = True
                    n = _heal(path)
                    _warn_once(f"unreadable entries in {path} were recompiled and removed ({n}; first: {text[:200]})")
            else:
                _warn_once(f"cannot write to {path} ({text[:200]}); compiling without a cache")
                _disable(text[:200])
