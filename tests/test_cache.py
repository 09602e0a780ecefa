"""jaxcouette.cache: the persistent compilation cache is on by default, respects a cache the user
configured, can be switched off, and never breaks a solve or changes a result — corrupt entries,
an unusable directory, a full disk, two processes filling it at once: at most one warning.

Every case runs in a fresh subprocess (the cache is process-wide JAX state) on two small programs,
``F0m(0.1, 0.25, 0)`` and ``F1m(0.1, 0.25, 2)`` (about a second of compilation each on a cold
cache); the default tier runs cold, warm and corrupt entries, the slow tier a user's cache, an
unusable directory, a full disk, two processes at once and the scalar solvers themselves.
"""
import json
import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

# prints the cache status, the number of warnings about the cache and γ, η* as exact hex floats
PROBE = r"""
import json, os, sys, warnings
if os.environ.get("JC_TEST_FSIZE"):  # simulate a full disk: write() beyond this size fails (EFBIG)
    import resource, signal
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    n = int(os.environ["JC_TEST_FSIZE"])
    resource.setrlimit(resource.RLIMIT_FSIZE, (n, n))
warnings.simplefilter("always")
import jax
jax.config.update("jax_enable_x64", True)
if len(sys.argv) > 1 and sys.argv[1]:
    jax.config.update("jax_compilation_cache_dir", sys.argv[1])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
import jaxcouette as jc
from jaxcouette import cache
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    if len(sys.argv) > 2 and sys.argv[2] == "solve":
        s = jc.solve_gas(1.2, z=0.25)
        i = jc.solve_impurity(1.2, alpha=0.5, mass_ratio=2.0)
        vals = [float(v).hex() for v in (s.gamma, s.eta, s.kappa, i.chi, i.eta1)]
    else:
        vals = [float(jc.F0m(0.1, 0.25, 0)).hex(), float(jc.F1m(0.1, 0.25, 2)).hex()]
n = sum("compilation cache" in str(x.message) for x in w)
print(json.dumps({"status": dict(cache.status()), "warnings": n, "vals": vals,
                  "jax_dir": jax.config.jax_compilation_cache_dir}))
"""


def _run(env_dir, user_dir="", extra_env=None, what="F"):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAXCOUETTE_CACHE"))}
    if env_dir is not None:
        env["JAXCOUETTE_CACHE_DIR"] = str(env_dir)
    env.update(extra_env or {})
    p = subprocess.Popen([sys.executable, "-c", PROBE, user_dir, what], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    return p


def _result(p, timeout=600):
    out, err = p.communicate(timeout=timeout)
    assert p.returncode == 0, err[-2000:]
    return json.loads(out.strip().splitlines()[-1])


def run(env_dir, **kw):  # noqa: D103
    return _result(_run(env_dir, **kw))


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The values without any cache (JAXCOUETTE_CACHE_DIR=off)."""
    r = run("off")
    assert r["status"]["source"] == "off" and r["jax_dir"] is None and r["warnings"] == 0
    return r["vals"]


def _entries(d):
    return sorted(pathlib.Path(d).glob("*-cache"))


@pytest.fixture(scope="module")
def filled(tmp_path_factory, reference):
    """On by default (the per-user directory, here under XDG_CACHE_HOME): a cold process writes
    the programs, a warm one reads them; both give the bits of the run without a cache."""
    home = tmp_path_factory.mktemp("xdg")
    d = home / "jaxcouette"
    cold = run(None, extra_env={"XDG_CACHE_HOME": str(home)})
    assert cold["status"]["source"] == "jaxcouette" and cold["jax_dir"] == str(d)
    assert cold["vals"] == reference and cold["warnings"] == 0
    assert len(_entries(d)) >= 2  # the two programs were written
    warm = run(d)
    assert warm["vals"] == reference and warm["warnings"] == 0
    return d


def test_on_by_default_then_warm(filled):
    assert filled.is_dir()


@pytest.mark.slow  # a fresh process each (the default tier keeps cold/warm/corrupt)
def test_user_cache_is_respected(tmp_path, reference):
    mine, users = tmp_path / "mine", tmp_path / "users"
    r = run(mine, user_dir=str(users))
    assert r["status"]["source"] == "user" and r["jax_dir"] == str(users)
    assert not mine.exists() and len(_entries(users)) >= 1 and r["vals"] == reference


def test_corrupt_entries(filled, reference):
    """Garbage and truncated entries: recompiled, removed, one warning; the next process is clean."""
    d = filled
    files = _entries(d)
    files[0].write_bytes(b"not a compiled program")
    for f in files[1:]:
        f.write_bytes(f.read_bytes()[: len(f.read_bytes()) // 2])
    r = run(d)
    assert r["vals"] == reference and r["warnings"] == 1
    again = run(d)
    assert again["vals"] == reference and again["warnings"] == 0


@pytest.mark.slow  # a fresh process each (the default tier keeps cold/warm/corrupt)
def test_unusable_directory(tmp_path, reference):
    """A cache path below a regular file cannot be created (this also holds for root, for whom
    permission bits do not stop writes): one warning, compiled without a cache."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = run(blocker / "cache")
    assert r["status"]["source"] == "unusable" and r["jax_dir"] is None
    assert r["vals"] == reference and r["warnings"] == 1


@pytest.mark.slow  # a fresh process each (the default tier keeps cold/warm/corrupt)
def test_full_disk(tmp_path, reference):
    """Writes fail as on a full disk (RLIMIT_FSIZE below the size of an entry, SIGXFSZ ignored, so
    write() fails with EFBIG): one warning, the cache is switched off, the result is unchanged."""
    r = run(tmp_path / "c", extra_env={"JC_TEST_FSIZE": "4096"})
    assert r["vals"] == reference and r["warnings"] == 1
    assert r["status"]["source"] == "unusable"


@pytest.mark.slow  # a fresh process each (the default tier keeps cold/warm/corrupt)
def test_two_processes_fill_it_at_once(tmp_path, reference):
    d = tmp_path / "c"
    procs = [_run(d) for _ in range(2)]
    rs = [_result(p) for p in procs]
    for r in rs:
        assert r["vals"] == reference and r["warnings"] <= 1
    assert len(_entries(d)) >= 2


@pytest.mark.slow
def test_solvers_cold_warm_and_corrupt(tmp_path):
    """The scalar solvers (critical point, gas, χ programs): same bits without a cache, cold, warm,
    and with every entry corrupted."""
    ref = run("off", what="solve")["vals"]
    d = tmp_path / "c"
    assert run(d, what="solve")["vals"] == ref
    assert run(d, what="solve")["vals"] == ref
    for f in _entries(d):
        f.write_bytes(b"garbage")
    r = run(d, what="solve")
    assert r["vals"] == ref and r["warnings"] == 1
