"""Test configuration.

* The tests (not the package) enable float64.
* A persistent compilation cache for the test session: programs with the same HLO that different
  tests build (e.g. two ``jax.jit(lambda a: solve_gas(a, alpha=0.5))``) compile once; between local
  runs the cache persists in ``.pytest_cache/jax-compilation-cache`` (on a clean CI clone it starts
  empty and still deduplicates within the session). ``JAXCOUETTE_TEST_CACHE=off`` disables it.
  jaxcouette respects a cache configured this way (jaxcouette.cache); subprocesses get it through
  ``JAXCOUETTE_CACHE_DIR``.
* ``tests/references`` is importable: ``import reference`` is the independent mpmath/SciPy
  implementation (tests/references/reference.py; not part of the package).
"""
import os
import pathlib
import sys

import jax
import pytest

jax.config.update("jax_enable_x64", True)

_REFERENCES = str(pathlib.Path(__file__).resolve().parent / "references")
if _REFERENCES not in sys.path:
    sys.path.insert(0, _REFERENCES)

_CACHE = os.environ.get("JAXCOUETTE_TEST_CACHE", str(pathlib.Path(__file__).resolve().parents[1]
                                                      / ".pytest_cache" / "jax-compilation-cache"))
if _CACHE != "off":
    jax.config.update("jax_compilation_cache_dir", _CACHE)
    # subprocesses (the CLI tests) use the same directory through jaxcouette's own setting
    os.environ.setdefault("JAXCOUETTE_CACHE_DIR", _CACHE)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


# ---------------------------------------------------------------------------------------------
# Optional compile profile (JAXCOUETTE_TEST_PROFILE=1): per test, the seconds JAX spent tracing,
# lowering and compiling (jax.monitoring duration events), printed at the end of the session. It
# says which tests pay for compilation and how many programs they build; not used by any assertion.
if os.environ.get("JAXCOUETTE_TEST_PROFILE"):
    import collections

    import pytest

    _EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace",
               "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
               "/jax/core/compile/backend_compile_duration": "compile"}
    _PROFILE = collections.defaultdict(lambda: collections.Counter())
    _CURRENT = ["(collection)"]

    def _listener(event, duration, **kw):
        kind = _EVENTS.get(event)
        if kind:
            c = _PROFILE[_CURRENT[0]]
            c[kind] += duration
            c[kind + "_n"] += 1

    jax.monitoring.register_event_duration_secs_listener(_listener)

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        _CURRENT[0] = item.nodeid
        yield
        _CURRENT[0] = "(between tests)"

    def pytest_terminal_summary(terminalreporter):
        rows = sorted(_PROFILE.items(), key=lambda kv: -(kv[1]["trace"] + kv[1]["lower"] + kv[1]["compile"]))
        tot = collections.Counter()
        for _, c in rows:
            tot.update(c)
        w = terminalreporter.write_line
        w(f"JAX compile profile: trace {tot['trace']:.1f} s ({tot['trace_n']}), lower {tot['lower']:.1f} s "
          f"({tot['lower_n']}), backend compile {tot['compile']:.1f} s ({tot['compile_n']} programs)")
        for name, c in rows[:30]:
            w(f"  {c['trace'] + c['lower'] + c['compile']:6.1f} s  trace {c['trace']:5.1f}  lower {c['lower']:5.1f}  "
              f"compile {c['compile']:5.1f} ({c['compile_n']:3d})  {name}")


# Files that share the compiled solver programs of tests/programs.py run on one xdist worker (the
# programs are compiled once there, not once per worker); every other file is its own group.
# (``--dist loadgroup`` in pyproject's addopts; without xdist the markers do nothing.)
_SHARED_PROGRAMS = {"test_critical.py", "test_fit.py", "test_gas.py", "test_impurity.py", "test_robustness.py",
                    "test_fit_reference.py",  # the fit programs of test_fit.py
                    "test_roots.py", "test_special.py"}  # the last two: to balance the two workers


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group("solver-programs" if name in _SHARED_PROGRAMS else name))
