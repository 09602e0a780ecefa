"""Test configuration.

* The tests (not the package) enable float64.
* A persistent compilation cache for the test session: programs with the same HLO that different
  tests build (e.g. two ``jax.jit(lambda a: solve_gas(a, alpha=0.5))``) compile once; between local
  runs the cache persists in ``.pytest_cache/jax-compilation-cache`` (on a clean CI clone it starts
  empty and still deduplicates within the session). ``JAXCOUETTE_TEST_CACHE=off`` disables it.
  jaxcouette respects a cache configured this way (jaxcouette.cache); subprocesses get it through
  ``JAXCOUETTE_CACHE_DIR``.
"""
import os
import pathlib

import jax

jax.config.update("jax_enable_x64", True)

_CACHE = os.environ.get("JAXCOUETTE_TEST_CACHE", str(pathlib.Path(__file__).resolve().parents[1]
                                                      / ".pytest_cache" / "jax-compilation-cache"))
if _CACHE != "off":
    jax.config.update("jax_compilation_cache_dir", _CACHE)
    # subprocesses (the CLI tests) use the same directory through jaxcouette's own setting
    os.environ.setdefault("JAXCOUETTE_CACHE_DIR", _CACHE)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
