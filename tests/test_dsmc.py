"""Tests of the DSMC simulator (jaxcouette.dsmc).

Most tests share one small ensemble run (module fixture ``ens``: one compiled program): member 0 is
a Couette flow (α = α12 = 0.5, μ = 2, U_w = 4, L = 8), member 1 an elastic gas at rest between walls
at T_w = 2 (α = α12 = 1, μ = 3) — the equilibrium check. Reference numbers hard-coded from
docs/theory.md (the package never reads the spec at run time):

* §5.3 / §10.2, "gk", α = 0.5 (z = 0.25): uniform shear flow a_th = 0.765465545, P_yy/p = 0.8,
  N = 0.6, η* = 0.64, M = 0;
* §9.5, run B2: the DSMC − theory offsets of the spec's 4×10⁴-particle validation run (used as the
  systematic allowance of the B2 test; the theory itself is evaluated here, at the measured a).
"""
import dataclasses
import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcouette as jc
from jaxcouette import dsmc
from jaxcouette.system import System

A_TH = 0.765465545  # docs/theory.md §10.2, gk alpha = 0.5
USF_REF = {"a": A_TH, "Pyy": 0.8, "N": 0.6, "eta": 0.64}  # §5.3
ROOT = pathlib.Path(__file__).resolve().parents[1]

# the fixture ensemble (members: Couette, equilibrium at rest)
ENS_KW = dict(alpha=[0.5, 1.0], wall_speed=[4.0, 0.0], wall_temperature=[1.0, 2.0], length=8.0,
              particles=2000, cells=20, mass_ratio=[[2.0], [3.0]], alpha12=[[0.5], [1.0]])
ENS_RUN = dict(key=7, steps=1100, transient=100, blocks=5)


def ens_setup(**kw):
    return dsmc.couette(**dict(ENS_KW, **kw))


@pytest.fixture(scope="module")
def ens():
    scene, params = ens_setup()
    return dsmc.simulate(scene, params, **ENS_RUN)


@pytest.fixture(scope="module")
def ens_m(ens):
    return dsmc.measure(ens)


def same_state(a, b):
    a = a._replace(key=jax.random.key_data(a.key))
    b = b._replace(key=jax.random.key_data(b.key))
    return all(np.array_equal(np.asarray(x), np.asarray(y))
               for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)))


def same_sums(r1, r2):
    return r1.sums.keys() == r2.sums.keys() and all(np.array_equal(r1.sums[k], r2.sums[k]) for k in r1.sums)


def child_env(**extra):
    """Environment of a subprocess that shares this session's persistent compilation cache."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), **extra)
    cache = jax.config.jax_compilation_cache_dir
    if cache:
        env.update(JAX_COMPILATION_CACHE_DIR=str(cache), JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
                   JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    return env


CHILD_PRELUDE = f"""
import jax, numpy as np
jax.config.update("jax_enable_x64", True)
from jaxcouette import dsmc
scene, params = dsmc.couette(**{ENS_KW!r})
"""


# ------------------------------------------------------------------------------------------ input
@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(alpha=0.0), "alpha"),
        (dict(alpha=1.5), "alpha"),
        (dict(particles=-5), "particles"),
        (dict(length=-1.0), "length"),
        (dict(wall_temperature=0.0), "wall_temperature"),
        (dict(mass_ratio=-1.0), "mass_ratio"),
        (dict(alpha12=2.0), "alpha12"),
        (dict(cells=0), "cells"),
        (dict(dt=0.0), "dt"),
        (dict(model="nope"), "model"),
        (dict(precision="float16"), "precision"),
        (dict(wall_speed=[1.0, 2.0], length=[1.0, 2.0, 3.0]), "ensemble"),
    ],
)
def test_bad_setup_raises(kw, name):
    args = dict(alpha=0.5, wall_speed=4.0, length=8.0, particles=400, cells=20, mass_ratio=2.0)
    with pytest.raises(ValueError, match=name):
        dsmc.couette(**dict(args, **kw))


def test_bad_run_arguments_raise():
    """Every bad argument raises ValueError naming it, before anything is compiled."""
    scene, params = dsmc.couette(alpha=0.5, wall_speed=4.0, length=8.0, particles=400, mass_ratio=2.0)
    with dsmc.CompileCounter() as cc:
        for kw, name in ((dict(steps=-1), "steps"), (dict(steps=10, transient=10), "transient"),
                         (dict(steps=10, blocks=0), "blocks"), (dict(steps=100, devices=0), "devices"),
                         (dict(steps=100, tables=(1, 0)), "tables")):
            with pytest.raises(ValueError, match=name):
                dsmc.simulate(scene, params, key=0, **kw)
        with pytest.raises(ValueError, match="sample"):
            dsmc.Scene(particles=100, sample=("foo",))
        with pytest.raises(ValueError, match="drag"):  # an inelastic gas in a scene without drag
            dsmc.simulate(dsmc.Scene(particles=100, drag=False), params._replace(
                alpha12=np.zeros(0), mass_ratio=np.zeros(0), size_ratio=np.zeros(0)), key=0, steps=10)
        with pytest.raises(ValueError, match="mass_ratio"):
            dsmc.simulate(scene, params._replace(mass_ratio=np.array([-2.0])), key=0, steps=100)
        with pytest.raises(ValueError, match="alpha"):
            dsmc.run_couette(alpha=-0.1, wall_speed=1.0)
        with pytest.raises(ValueError, match="particles"):
            dsmc.run_couette(alpha=0.5, wall_speed=1.0, particles=0)
    assert cc.count == 0


# ---------------------------------------------------------------- the scene pays only for its physics
def _eqn_count(scene, params):
    st = dsmc.init_state(scene, params, 0)
    jaxpr = jax.make_jaxpr(lambda s: dsmc.single_step(scene, params, s, sample=True))(st)

    def count(j):
        n = 0
        for e in j.eqns:
            n += 1
            for p in e.params.values():
                for q in (p if isinstance(p, (tuple, list)) else (p,)):
                    if hasattr(q, "jaxpr") and hasattr(q.jaxpr, "eqns"):  # ClosedJaxpr
                        n += count(q.jaxpr)
                    elif hasattr(q, "eqns"):  # Jaxpr
                        n += count(q)
        return n

    return count(jaxpr.jaxpr)


def test_scene_only_pays_for_declared_physics():
    kw = dict(alpha=0.5, wall_speed=4.0, length=8.0, particles=400, cells=20)
    full = dsmc.couette(**kw, mass_ratio=2.0)
    two = dsmc.couette(**kw, mass_ratio=(2.0, 0.5))
    no_imp = dsmc.couette(**kw)
    elastic = dsmc.couette(**dict(kw, alpha=1.0))
    few = dsmc.couette(**kw, sample=("density", "velocity"))
    assert dsmc.init_state(*no_imp, 0).impurities == ()
    assert not elastic[0].drag and no_imp[0].drag
    assert not dsmc.couette(**dict(kw, alpha=1.0), mass_ratio=2.0)[0].drag  # gk: alpha12 = 1 has no drag
    assert len(few[0].sample_columns) == 4 and len(full[0].sample_columns) == 13
    assert two[0].species == ("gas", "impurity0", "impurity1")
    n_full, n_two, n_noimp, n_el, n_few = (_eqn_count(*s) for s in (full, two, no_imp, elastic, few))
    assert n_full > 1.5 * n_noimp
    assert n_two - n_full == pytest.approx(n_full - n_noimp, rel=0.1)  # each tracer costs the same
    assert n_el < n_noimp
    assert n_few < n_noimp



def test_tracers_never_act_on_the_gas(ens):
    """The gas's trajectory and sums are bit-identical with and without the tracer species (tracers
    never act on the gas, and the gas's random stream does not depend on them): the fixture
    ensemble (one tracer per member) against the same ensemble without tracers."""
    kw = {k: v for k, v in ENS_KW.items() if k not in ("mass_ratio", "alpha12")}
    alone = dsmc.simulate(*dsmc.couette(**kw), **ENS_RUN)
    assert alone.scene.species == ("gas",)
    for f in ("y", "v", "aux"):
        np.testing.assert_array_equal(np.asarray(getattr(alone.state.gas, f)), np.asarray(getattr(ens.state.gas, f)))
    np.testing.assert_array_equal(alone.sums["gas"], ens.sums["gas"])


# ------------------------------------------------------------------------ reproducibility and I/O
def test_same_key_bit_identical_and_save_load(ens, ens_m, tmp_path):
    scene, params = ens_setup()
    r2 = dsmc.simulate(scene, params, **ENS_RUN)
    r3 = dsmc.simulate(scene, params, **dict(ENS_RUN, key=8))
    assert same_sums(ens, r2) and same_state(ens.state, r2.state)
    assert not np.array_equal(ens.sums["gas"], r3.sums["gas"])
    path = tmp_path / "run.npz"
    ens.save(path)
    back = dsmc.load_result(path)
    assert back.scene == scene and same_sums(ens, back)
    np.testing.assert_array_equal(back.params.wall_speed, params.wall_speed)
    meta = back.metadata
    assert meta["versions"]["jax"] == jax.__version__ and meta["settings"]["steps"] == ENS_RUN["steps"]
    with pytest.raises(dataclasses.FrozenInstanceError):  # results are values: derive, never overwrite
        back.scene = scene
    m2 = dsmc.measure(back)
    np.testing.assert_array_equal(m2.a, ens_m.a)


@pytest.mark.slow
def test_member_alone_equals_ensemble_member(ens):
    """A member run on its own with its member key is bit for bit the ensemble member (another
    compiled program: ensemble size 1)."""
    scene, params = ens_setup()
    one = dsmc.simulate(scene, params.member(0), **dict(ENS_RUN, key=dsmc.member_keys(7, 2)[0]))
    assert all(np.array_equal(ens.sums[k][0], one.sums[k]) for k in one.sums)


def test_chunking_and_table_sizes_do_not_change_results(ens):
    """Random numbers depend only on (key, step, species, event, row) and the block accumulators
    travel inside the compiled program: chunking, continuing from a state, and event-table sizes
    (an overflow is redone with a larger table) change no bit. The negative control restarts the
    step counter at a chunk boundary — what a chunk-local RNG (fold_in of the loop index) does —
    and the comparison does catch it."""
    scene, params = ens_setup()
    fine = dsmc.simulate(scene, params, **ENS_RUN, chunk_steps=7)  # 1-group chunks: ~200 calls
    assert same_sums(ens, fine) and same_state(ens.state, fine.state)
    # two segments (the trajectory does not depend on the sampling schedule either)
    seg = dict(key=7, steps=550, transient=50, blocks=5)
    s1 = dsmc.simulate(scene, params, **seg)
    s2 = dsmc.simulate(scene, params, **seg, state=s1.state)
    assert same_state(ens.state, s2.state)
    bad = dsmc.simulate(scene, params, **seg, state=s1.state._replace(step=s1.state.step * 0))
    assert not same_state(ens.state, bad.state)
    # tables far too small: overflows in the first chunks, redone with grown tables
    tiny = dsmc.simulate(scene, params, **seg, tables=(8, 1))
    assert tiny.budgets[0] > 8 and same_sums(s1, tiny) and same_state(s1.state, tiny.state)


# ----------------------------------------------------------------------- devices and checkpoints
@pytest.mark.slow  # subprocess runs (20 s, 11 s); resume of run_couette checkpoints stays in the default tier
def test_sharded_ensemble_equals_single_device(ens, tmp_path):
    """Two forced host devices, one member each (shard_map): the trajectories are bitwise those of
    the one-device run; the sampled sums agree to rounding (XLA partitions their reductions
    differently, measured ≤ 3e-16 relative)."""
    out = tmp_path / "sharded.npz"
    code = CHILD_PRELUDE + f"""
assert len(jax.devices()) == 2
r = dsmc.simulate(scene, params, devices=2, **{ENS_RUN!r})
sp = r.state.species
np.savez({str(out)!r}, **{{f"sums_{{k}}": v for k, v in r.sums.items()}},
         **{{f"s{{i}}_{{f}}": np.asarray(getattr(s, f)) for i, s in enumerate(sp) for f in ("y", "v", "aux")}},
         devices=r.devices)
"""
    env = child_env(XLA_FLAGS="--xla_force_host_platform_device_count=2")
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=300)
    with np.load(out) as f:
        assert int(f["devices"]) == 2
        for i, s in enumerate(ens.state.species):
            for fld in ("y", "v", "aux"):
                np.testing.assert_array_equal(f[f"s{i}_{fld}"], np.asarray(getattr(s, fld)))
        for k, v in ens.sums.items():
            np.testing.assert_allclose(f[f"sums_{k}"], v, rtol=1e-13, atol=1e-13 * np.abs(v).max())


@pytest.mark.slow
def test_sharded_ensemble_padded_to_the_device_count():
    """Three members on two forced host devices ("all"): padded with a copy of the last member,
    which is dropped; equal to one device (trajectories bitwise, sums to rounding)."""
    code = CHILD_PRELUDE + """
assert len(jax.devices()) == 2
sc3, p3 = dsmc.couette(alpha=[0.5, 0.7, 0.9], wall_speed=3.0, length=6.0, particles=400, cells=10)
r3 = [dsmc.simulate(sc3, p3, key=2, steps=120, transient=20, blocks=2, devices=d) for d in ("all", 1)]
assert r3[0].devices == 2 and r3[1].devices == 1
assert np.array_equal(np.asarray(r3[0].state.gas.v), np.asarray(r3[1].state.gas.v))
assert np.allclose(r3[0].sums["gas"], r3[1].sums["gas"], rtol=1e-13, atol=1e-13 * np.abs(r3[1].sums["gas"]).max())
"""
    env = child_env(XLA_FLAGS="--xla_force_host_platform_device_count=2")
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=300)

@pytest.mark.slow  # subprocess runs (20 s, 11 s); resume of run_couette checkpoints stays in the default tier
def test_checkpoint_kill_and_resume(ens, tmp_path):
    """A run killed with SIGKILL (no clean-up) after it wrote a restart file resumes (the same
    simulate call again) to the same bits as the run that was never interrupted: block sums and
    final particle state. Another run's call with that path, or a truncated file, is refused."""
    ck = tmp_path / "run.ckpt.npz"
    steps = 3000
    run = dict(key=7, steps=steps, transient=500, blocks=5, chunk_steps=250)
    code = CHILD_PRELUDE + f"""
dsmc.simulate(scene, params, checkpoint={str(ck)!r}, checkpoint_every_seconds=0, progress=False, **{run!r})
"""
    child = subprocess.Popen([sys.executable, "-c", code], env=child_env())
    try:
        deadline = time.time() + 240
        pos = 0
        while time.time() < deadline and child.poll() is None:
            if ck.exists():
                pos = dsmc.load_checkpoint(ck).position
                if pos >= 750:
                    break
            time.sleep(0.02)
        alive = child.poll() is None
        child.send_signal(signal.SIGKILL)
        child.wait(30)
    finally:
        if child.poll() is None:
            child.kill()
    assert alive and child.returncode == -signal.SIGKILL, "the child finished before it was killed"
    info = dsmc.load_checkpoint(ck)
    assert 750 <= info.position < steps and info.scene == ens.scene
    assert info.metadata["versions"]["jax"] == jax.__version__
    scene, params = ens_setup()
    # the same call again resumes; another run's call, or a damaged file, is refused and the
    # file is left as it was
    before = ck.read_bytes()
    with pytest.raises(ValueError, match=r"checkpoint of another run \(params.wall_velocity_upper differ"):
        dsmc.simulate(scene, params._replace(wall_velocity_upper=params.wall_velocity_upper + 1.0), checkpoint=ck,
                      **run)
    with pytest.raises(ValueError, match=r"checkpoint of another run \(key differ"):
        dsmc.simulate(scene, params, checkpoint=ck, **dict(run, key=8))
    bad = tmp_path / "truncated.ckpt.npz"
    bad.write_bytes(before[: len(before) // 2])
    with pytest.raises(ValueError, match="truncated.ckpt.npz: not a readable jaxcouette DSMC checkpoint"):
        dsmc.simulate(scene, params, checkpoint=bad, **run)
    assert ck.read_bytes() == before and bad.read_bytes() == before[: len(before) // 2]
    resumed = dsmc.simulate(scene, params, checkpoint=ck, progress=False, **run)
    assert resumed.metadata["resumed_from"]["position"] == info.position
    straight = dsmc.simulate(scene, params, **run)
    assert same_sums(straight, resumed) and same_state(straight.state, resumed.state)
    assert not ck.exists()  # a completed run removes its restart file


def test_run_couette_checkpoint_every_steps_resumes(ens, ens_m, tmp_path, monkeypatch):
    """run_couette(checkpoint=PATH, checkpoint_every_steps=n): a run that dies right after its
    first restart file is finished by the same call again, bit-identical to the fixture run. The
    older checkpoint_every takes a string with its unit (FutureWarning) and refuses a plain number
    (it meant seconds) with an error naming both new keywords."""
    ck = tmp_path / "rc.ckpt.npz"
    write = dsmc.checkpoint.write_checkpoint

    def write_then_die(path, run):
        write(path, run)
        raise KeyboardInterrupt("killed after the first restart file")

    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write_then_die)
    with pytest.raises(KeyboardInterrupt):
        dsmc.run_couette(**ENS_KW, **ENS_RUN, checkpoint=ck, checkpoint_every_steps=200)
    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write)
    info = dsmc.load_checkpoint(ck)
    assert 200 <= info.position < ENS_RUN["steps"]
    with pytest.warns(FutureWarning, match="checkpoint_every_steps=200"):  # an old script, unit in the string
        m = dsmc.run_couette(**ENS_KW, **ENS_RUN, checkpoint=ck, checkpoint_every="200 steps")
    for k in ("a", "gamma", "chi", "cov_a_chi"):
        assert np.array_equal(np.asarray(getattr(m, k)), np.asarray(getattr(ens_m, k))), k
    assert not ck.exists()
    with pytest.raises(ValueError, match=r"checkpoint_every=500 is ambiguous.*SECONDS.*"
                                         r"checkpoint_every_seconds=500.*checkpoint_every_steps=500"):
        dsmc.run_couette(**ENS_KW, **ENS_RUN, checkpoint=ck, checkpoint_every=500)
    for kw, name in ((dict(checkpoint_every="10 minutes"), "checkpoint_every"),
                     (dict(checkpoint_every="0 steps"), "checkpoint_every"),
                     (dict(checkpoint_every=-1.0), "checkpoint_every"),
                     (dict(checkpoint_every_steps=0), "checkpoint_every_steps"),
                     (dict(checkpoint_every_steps=2.5), "checkpoint_every_steps"),
                     (dict(checkpoint_every_steps="200 steps"), "checkpoint_every_steps"),
                     (dict(checkpoint_every_seconds=-1.0), "checkpoint_every_seconds"),
                     (dict(checkpoint_every="200 steps", checkpoint_every_steps=200), "checkpoint_every")):
        with pytest.raises(ValueError, match=name):
            dsmc.run_couette(**ENS_KW, **ENS_RUN, checkpoint=ck, **kw)
    assert not ck.exists()
    # the interval rule: steps and/or seconds, whichever first; neither: every 300 s
    iv = dsmc.checkpoint.checkpoint_interval
    assert iv() == (None, 300.0) and iv(steps=500) == (500, None) and iv(seconds=0) == (None, 0.0)
    both = iv(steps=500, seconds=60)
    assert both.due(500, 1.0) and both.due(10, 60.0) and not both.due(499, 59.0)


def test_wall_velocity_shift_is_galilean(ens, ens_m):
    """Both walls of the fixture ensemble moved by V = 3 (wall_velocity_lower/upper; the same scene,
    the same program, the same keys): a, γ, η*, N, M, P_yy/p, χ within one error of the unshifted
    members (equal to rounding: the step is shift-invariant but for the last bits), u_x shifted by
    V. The CSV rows keep wall_speed and wall_temperature beside the per-wall values."""
    V = 3.0
    scene, params = ens_setup()
    shifted = params._replace(wall_velocity_lower=params.wall_velocity_lower + V,
                              wall_velocity_upper=params.wall_velocity_upper + V)
    r = dsmc.simulate(scene, shifted, **ENS_RUN)
    m = dsmc.measure(r)
    for k in ("a", "gamma", "eta", "N", "M", "Pyy", "chi"):
        x, x0 = np.asarray(getattr(m, k)), np.asarray(getattr(ens_m, k))
        assert np.all(np.abs(x - x0) <= np.asarray(getattr(ens_m, k + "_err"))), (k, x, x0)
    for i in range(2):
        du = dsmc.profiles(r, "gas", member=i)["u"][:, 0] - dsmc.profiles(ens, "gas", member=i)["u"][:, 0]
        np.testing.assert_allclose(du, V, atol=1e-9)
    row = m.rows()[0]
    assert (row["wall_speed"], row["wall_temperature"]) == (4.0, 1.0)
    assert (row["wall_velocity_lower"], row["wall_velocity_upper"]) == (-2.0 + V, 2.0 + V)


def test_files_of_the_older_layout_load_and_resume(ens, tmp_path, monkeypatch):
    """Result and checkpoint files written before the per-wall fields (format /1: params
    wall_speed, wall_temperature) load as their symmetric walls, bit for bit: a result gives the
    same measurement, a restart file (converted from one of this run) resumes to the fixture run."""
    old_walls = lambda d: dict({k: v for k, v in d.items() if not k.startswith("wall_")},  # noqa: E731
                               wall_speed=np.asarray(ens.params.wall_speed).tolist(),
                               wall_temperature=np.asarray(ens.params.wall_temperature).tolist())
    path = tmp_path / "r.npz"
    ens.save(path)
    with np.load(path) as f:
        arrays = {k: np.array(f[k]) for k in f.files}
    meta = json.loads(str(arrays.pop("metadata")))
    meta["format"] = "jaxcouette.dsmc.result/1"
    meta["settings"]["params"] = old_walls(meta["settings"]["params"])
    np.savez(path, metadata=np.array(json.dumps(meta)), **arrays)
    back = dsmc.load_result(path)
    assert all(np.array_equal(a, b) for a, b in zip(back.params, ens.params))
    ck = tmp_path / "old.ckpt.npz"
    write = dsmc.checkpoint.write_checkpoint

    def write_then_die(path, run):
        write(path, run)
        raise KeyboardInterrupt

    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write_then_die)
    scene, params = ens_setup()
    with pytest.raises(KeyboardInterrupt):
        dsmc.simulate(scene, params, checkpoint=ck, checkpoint_every_steps=200, **ENS_RUN)
    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write)
    with np.load(ck) as f:
        arrays = {k: np.array(f[k]) for k in f.files}
    meta = json.loads(str(arrays.pop("checkpoint")))
    meta["settings"]["format"] = "jaxcouette.dsmc.checkpoint/1"
    p = old_walls({k[len("params_"):]: arrays.pop(k) for k in list(arrays) if k.startswith("params_")})
    np.savez(ck, checkpoint=np.array(json.dumps(meta)), **{f"params_{k}": np.asarray(v) for k, v in p.items()},
             **arrays)
    assert all(np.array_equal(a, b) for a, b in zip(dsmc.load_checkpoint(ck).params, params))
    resumed = dsmc.simulate(scene, params, checkpoint=ck, **ENS_RUN)
    assert resumed.metadata["resumed_from"]["position"] >= 200 and resumed.scene is scene  # a new value
    assert same_sums(resumed, ens) and same_state(resumed.state, ens.state)


def test_equal_models_are_one_scene_one_program_one_checkpoint(ens, tmp_path, monkeypatch):
    """model=jc.GK, "gk" and CollisionModel("mine", 1.0) are one scene: equal, same hash, no new
    compilation, and each accepts the other's restart file."""
    s_gk, p = ens_setup()
    s_obj, _ = ens_setup(model=jc.GK)
    s_lab, _ = ens_setup(model=jc.CollisionModel("mine", 1.0))
    assert s_gk == s_obj == s_lab and hash(s_gk) == hash(s_obj) == hash(s_lab) and s_obj.model == "gk"
    ck = tmp_path / "gk.ckpt.npz"
    run = dict(ENS_RUN, steps=300, transient=100)
    write = dsmc.checkpoint.write_checkpoint

    def write_then_die(path, r):
        write(path, r)
        raise KeyboardInterrupt

    with dsmc.CompileCounter() as cc:
        monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write_then_die)
        with pytest.raises(KeyboardInterrupt):
            dsmc.simulate(s_gk, p, checkpoint=ck, checkpoint_every_seconds=0, **run)
        monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write)
        r = dsmc.simulate(s_obj, p, checkpoint=ck, **run)  # the jc.GK call resumes the "gk" file
        straight = dsmc.simulate(s_gk, p, **run)
    assert cc.count == 0, cc.count
    assert r.metadata["resumed_from"]["position"] > 0 and same_sums(r, straight)


def custom_z(alpha):  # module level: a CustomModel of these functions can be saved by reference
    return 0.6 * (1.0 - alpha)


def custom_rates(chi, *, alpha, alpha12, mass_ratio, size_ratio):
    return jc.GK.rates(chi, alpha=alpha, alpha12=alpha12, mass_ratio=mass_ratio, size_ratio=size_ratio)


def test_non_preset_models_serialise_losslessly(tmp_path):
    """A CollisionModel of another rho and a CustomModel of importable functions survive
    Scene.to_dict -> JSON -> from_dict (equal scene, same hash); a lambda model is refused by
    name when a lossless form is needed, and stays describable in metadata."""
    from jaxcouette.models import model_from_dict, model_to_dict

    for model in (jc.CollisionModel("rho12", 1.2), jc.CustomModel("mine", custom_z, custom_rates)):
        sc = dsmc.Scene(particles=400, impurities=(400,), cells=10, model=model)
        back = dsmc.Scene.from_dict(json.loads(json.dumps(sc.to_dict())))
        assert back == sc and hash(back) == hash(sc)
        assert model_from_dict(model_to_dict(model)) == jc.models.canonical_model(model)
    lam = jc.CustomModel("lam", lambda a: 0.5 * (1 - a))
    sc = dsmc.Scene(particles=400, cells=10, model=lam)
    with pytest.raises(ValueError, match="z_of_alpha.*not importable"):
        sc.to_dict()
    assert sc.to_dict(strict=False)["model"]["name"] == "lam"
    with pytest.raises(ValueError, match="not importable"):
        dsmc.simulate(sc, dsmc.make_params(n_impurities=0, alpha=0.5, dt=0.01, length=8.0),
                      key=0, steps=20, blocks=1, checkpoint=tmp_path / "x.npz")


@pytest.mark.slow
def test_custom_model_run_saves_loads_and_resumes(tmp_path, monkeypatch):
    """A run of a CustomModel scene writes a restart file, resumes from it (bit-identical) and
    its saved result loads with the same scene."""
    model = jc.CustomModel("mine", custom_z, custom_rates)
    scene, params = dsmc.couette(alpha=0.5, wall_speed=4.0, length=8.0, particles=400, cells=10,
                                 mass_ratio=2.0, model=model)
    run = dict(key=3, steps=400, transient=100, blocks=3, chunk_steps=100)
    ck = tmp_path / "c.ckpt.npz"
    write = dsmc.checkpoint.write_checkpoint

    def write_then_die(path, r):
        write(path, r)
        raise KeyboardInterrupt

    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write_then_die)
    with pytest.raises(KeyboardInterrupt):
        dsmc.simulate(scene, params, checkpoint=ck, checkpoint_every_seconds=0, **run)
    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write)
    assert dsmc.load_checkpoint(ck).scene == scene
    r = dsmc.simulate(scene, params, checkpoint=ck, **run)
    assert same_sums(r, dsmc.simulate(scene, params, **run))
    r.save(tmp_path / "c.npz")
    assert dsmc.load_result(tmp_path / "c.npz").scene == scene
    assert dsmc.measure(r).system.model == model


@pytest.fixture(scope="module")
def two_tracers():
    """A real tiny Couette ensemble with two tracer species (mu = 2, 0.5) in each gas."""
    return dsmc.run_couette(alpha=0.5, wall_speed=[4.0, 6.0], length=8.0, particles=400, cells=10,
                            mass_ratio=(2.0, 0.5), steps=300, transient=100, blocks=4, key=5)


def test_measurement_carries_its_system_and_the_numpy_shapes(two_tracers, ens_m):
    m = two_tracers
    assert m.a.shape == (2,) and m.chi.shape == (2, 2) and m.replicates["chi"].shape == (2, 4, 2)
    s = m.system
    assert s == System.of(alpha=0.5, model="gk", mass_ratio=(2.0, 0.5))
    assert s.mass_ratio == (2.0, 0.5) and s.alpha12 == (0.5, 0.5) and not s.scalar_tracer
    assert System.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    assert m.member(1).system == s
    # the fixture ensemble: members of different systems; .systems has one each, .system refuses
    assert len(ens_m.systems) == 2 and ens_m.systems[1].alpha == 1.0
    with pytest.raises(ValueError, match=r"differ in alpha \(0.5 vs 1.0\).*mass_ratio \(2.0 vs 3.0\)"):
        ens_m.system


def test_measurements_to_fit_data_on_real_runs(two_tracers, ens_m):
    """Measurement -> FitData (FitData.from_measurements, the one route) on real runs: the chosen
    tracer by index or mass ratio, its μ and ω set, values and covariances those of the measurement,
    the runs' System carried; mixtures of systems refused by name."""
    from jaxcouette.fit import FitData

    m = two_tracers
    d = FitData.from_measurements(m, tracer=1)
    assert isinstance(d, FitData) and d.mass_ratio == 0.5 and d.size_ratio == 1.0
    assert d.system == m.system.select(1) and d.system.tracers[0].alpha12 == 0.5
    np.testing.assert_array_equal(d.a, m.a)
    np.testing.assert_array_equal(d.chi, m.chi[:, 1])
    np.testing.assert_array_equal(d.cov_a_chi, m.cov_a_chi[:, 1])
    np.testing.assert_array_equal(d.cov_gamma_chi, m.cov_gamma_chi[:, 1])
    np.testing.assert_array_equal(d.cov_a_gamma, m.cov_a_gamma)
    assert not d.notes
    e = FitData.from_measurements(m, tracer=0.5)
    assert all(np.array_equal(getattr(d, k), getattr(e, k)) for k in ("a", "chi", "chi_err"))
    with pytest.raises(ValueError, match=r"2 tracer species \(mass ratios \[2.0, 0.5\]\)"):
        FitData.from_measurements(m)
    with pytest.raises(ValueError, match="tracer=3: the system's tracer mass ratios"):
        FitData.from_measurements(m, tracer=3.0)
    with pytest.raises(ValueError, match=r"mass_ratio=2.0 but the measurements were run with mass_ratio = 0.5"):
        FitData.from_measurements(m, tracer=1, mass_ratio=2.0)
    gas = FitData.from_measurements(m, observables=("gamma",))
    assert gas.chi is None and gas.mass_ratio is None and gas.a.shape == (2,) and gas.system == m.system.gas()
    # several runs of one system concatenate; another system is refused, naming what differs
    both = FitData.from_measurements([m.member(0), m], tracer=2.0)
    assert both.a.shape == (3,) and both.mass_ratio == 2.0
    with pytest.raises(ValueError, match=r"member 1 is another physical system than .* member 0 \(alpha"):
        FitData.from_measurements(ens_m)
    with pytest.raises(ValueError, match=r"alpha \(1.0 vs 0.5\)"):
        FitData.from_measurements([m.member(0), ens_m.member(1)], tracer=0)


# ---------------------------------------------------------------------------- float32 particles
@pytest.mark.slow  # 7 s
def test_float32_state_is_opt_in_per_run(ens_m):
    scene, params = ens_setup(precision="float32")
    x64 = jax.config.jax_enable_x64
    r = dsmc.simulate(scene, params, **dict(ENS_RUN, key=11))  # same length: the flow is still settling
    assert jax.config.jax_enable_x64 == x64 and jnp.zeros(()).dtype == jnp.float64  # nothing global
    assert r.state.gas.v.dtype == jnp.float32 and r.state.gas.y.dtype == jnp.float32
    assert all(v.dtype == np.float64 for v in r.sums.values())
    m = dsmc.measure(r)
    # another trajectory of the same ensemble: statistically equal to the float64 fixture
    # (5 combined jackknife standard errors; float32 rounding, 1e-7, is far below the noise)
    for k in ("a", "eta", "chi"):
        d = np.abs(np.asarray(getattr(m, k)) - np.asarray(getattr(ens_m, k)))[0]
        s = np.hypot(np.asarray(getattr(m, k + "_err")), np.asarray(getattr(ens_m, k + "_err")))[0]
        assert np.all(d < 5 * s), (k, d, s)


# ------------------------------------------------------------------------------- physics units
# Standard deviations of 1000-step averages of the equilibrium member (the fixture's sampled window),
# measured over 80 windows of a 8.1×10⁴-step run by benchmarks/dsmc_equilibrium_noise.py (key 1;
# correlation times 100–1150 steps, so block errors of a 1000-step run would understate the global
# modes): n_residual = rms over cells of n − its linear tilt.
EQUILIBRIUM_SIGMA = {"n_residual": 0.0295, "tilt": 0.0121, "T": 0.0466, "T1": 0.0432, "ux": 0.0911,
                     "uy": 0.0155, "N": 0.0179, "M": 0.0172, "Pyy": 0.0101, "N1": 0.0152, "M1": 0.0170,
                     "Pyy1": 0.0082, "chi": 0.0180, "q": 0.0114}


def test_equilibrium_at_rest(ens, ens_m):
    """Member 1: elastic gas + impurity (μ = 3) at rest between walls at T_w = 2: uniform density,
    T = T1 = T_w, no flow, isotropic pressure, no heat flux, χ = 1.

    The BGK step conserves energy and momentum only on average, so the gas temperature, its mean
    velocity and the density tilt random-walk and only the walls pull them back (1/e times of
    850–1150 steps, longer than the whole sampled window): jackknife block errors cannot see
    those modes. The tolerance of every check is 5 standard deviations of a 1000-step average
    measured in a long calibration run (EQUILIBRIUM_SIGMA) — e.g. 23 % for the mean temperature.
    Checked with tests/mutants.py: this test does *not* see a wall emitting at √2 T_w (the gas
    starts at T_w and the walls pull it over ~1000 steps); the wall law has its own test below.
    """
    sig = EQUILIBRIUM_SIGMA
    assert ens.samples_per_block * ens.blocks * ens.scene.sample_every == 1000
    g = dsmc.profiles(ens, "gas", member=1)
    i = dsmc.profiles(ens, "impurity0", member=1)
    m = ens_m.member(1)
    n = g["n"]
    assert np.mean(n) == pytest.approx(1.0, abs=1e-12)  # exactly: all particles are in the channel
    tilt, icpt = np.polyfit(g["y"], n, 1)
    assert abs(tilt) < 5 * sig["tilt"]
    assert np.max(np.abs(n - (tilt * g["y"] + icpt))) < 5 * sig["n_residual"]
    T_w = 2.0
    checks = {"T": np.mean(g["T"]) / T_w - 1, "T1": np.mean(i["T"]) / T_w - 1, "ux": np.mean(g["u"][:, 0]),
              "uy": np.mean(g["u"][:, 1]), "q": np.mean(g["q"][:, 1] / (n * g["T"] ** 1.5)),
              "chi": float(m.chi[0]) - 1, "Pyy": float(m.Pyy) - 1, "Pyy1": float(m.Pyy1[0]) - 1,
              "N": float(m.N), "M": float(m.M), "N1": float(m.N1[0]), "M1": float(m.M1[0])}
    for k, dev in checks.items():
        assert abs(dev) < 5 * sig[k], (k, dev, sig[k])


def test_walls_emit_a_flux_maxwellian_at_the_wall_temperature():
    """Every particle about to cross the top wall (at rest, T_w = 2) is re-emitted from the wall's
    flux-weighted Maxwellian: <v_x²> = <v_z²> = T_w/m, <v_y²> = 2 T_w/m, v_y < 0, <v_x> = <v_z> = 0.
    Tolerances: 5 standard errors of the N = 20 000 means (var(v_x²) = 2T² for a Gaussian
    component, var(v_y²) = 4T² for v_y² = 2T·Exp(1): 5σ = 5 % of T_w at this N) — a wall at
    1.1 T_w fails. The equilibrium test above cannot see the wall temperature (its gas starts at
    T_w and the walls pull it over ~1000 steps)."""
    N, T_w = 20_000, 2.0
    scene, params = dsmc.couette(alpha=1.0, wall_speed=0.0, wall_temperature=T_w, length=8.0, particles=N)
    st = dsmc.init_state(scene, params, 4)
    half = float(params.length) / 2
    gas = st.gas._replace(y=jnp.full((N,), half - 1e-4), v=jnp.tile(jnp.array([0.0, 3.0, 0.0]), (N, 1)))
    new = dsmc.single_step(scene, params, st._replace(species=(gas,) + st.species[1:])).state.gas
    v = np.asarray(new.v)
    assert np.all(v[:, 1] < 0) and np.all(np.asarray(new.y) < half)  # every particle came off the wall
    se = T_w * math.sqrt(2.0 / N)  # standard error of <v_x²>, <v_z²> (and of <v_y²>/2)
    assert abs(np.mean(v[:, 0] ** 2) - T_w) < 5 * se and abs(np.mean(v[:, 2] ** 2) - T_w) < 5 * se
    assert abs(np.mean(v[:, 1] ** 2) - 2 * T_w) < 5 * 2 * T_w / math.sqrt(N)
    assert abs(np.mean(v[:, 0])) < 5 * math.sqrt(T_w / N) and abs(np.mean(v[:, 2])) < 5 * math.sqrt(T_w / N)


def test_each_wall_emits_its_own_flux_maxwellian():
    """Per-wall values (wall_velocity_lower/upper, wall_temperature_lower/upper): particles about to
    cross the lower wall (u = 1.5, T = 0.5) and the upper wall (u = -1, T = 2) are re-emitted from
    their own wall's flux Maxwellian (⟨v_x⟩ = u, var v_x = var v_z = T, ⟨v_y²⟩ = 2T, v_y away from
    the wall). Tolerances: 5 standard errors of the N/2 = 10 000 means, as in the test above (the
    shapes of the test above: its compiled operations are reused)."""
    N = 20_000
    walls = dict(lower=(1.5, 0.5), upper=(-1.0, 2.0))
    scene, params = dsmc.couette(alpha=1.0, length=8.0, particles=N,
                                 wall_velocity_lower=walls["lower"][0], wall_velocity_upper=walls["upper"][0],
                                 wall_temperature_lower=walls["lower"][1], wall_temperature_upper=walls["upper"][1])
    st = dsmc.init_state(scene, params, 4)
    half = float(params.length) / 2
    top = np.arange(N) < N // 2
    y = jnp.where(top, half - 1e-4, -half + 1e-4)
    v = jnp.stack([jnp.zeros(N), jnp.where(top, 3.0, -3.0), jnp.zeros(N)], axis=1)
    new = dsmc.single_step(scene, params, st._replace(species=(st.gas._replace(y=y, v=v),))).state.gas
    vv, yy, n = np.asarray(new.v), np.asarray(new.y), N // 2
    for sel, (u, T), sign in ((top, walls["upper"], -1), (~top, walls["lower"], 1)):
        w = vv[sel]
        assert np.all(sign * w[:, 1] > 0) and np.all(np.abs(yy[sel]) < half)
        assert abs(np.mean(w[:, 0]) - u) < 5 * math.sqrt(T / n) and abs(np.mean(w[:, 2])) < 5 * math.sqrt(T / n)
        assert abs(np.mean((w[:, 0] - u) ** 2) - T) < 5 * T * math.sqrt(2 / n)
        assert abs(np.mean(w[:, 2] ** 2) - T) < 5 * T * math.sqrt(2 / n)
        assert abs(np.mean(w[:, 1] ** 2) - 2 * T) < 5 * 2 * T / math.sqrt(n)


def test_relaxation_conserves_on_average_and_drag_cools():
    """One collision stage in a homogeneous box: momentum and energy are conserved by the BGK step
    (Lees–Edwards: exactly; walls: on average, no fix-up), and the drag multiplies the peculiar
    energy by exp(-zeta dt), zeta = z n T_mid^½ at the midpoint T_mid = T e^{-zeta0 dt/2} of the stage. Tolerances: the energy change of the relaxation is a sum of ~N ν dt
    independent replacements, each with variance 3T² (two independent kinetic energies), hence
    σ(ΔE)/E = (3 N ν dt)^½ / (3N/2) — 4 of those; momentum per component: σ = (2 T N ν dt)^½/N."""
    N = 50_000
    scene, params = dsmc.usf(alpha=1.0, shear_rate=0.0, particles=N, dt=0.05)
    st = dsmc.init_state(scene, params, 0)
    st = st._replace(species=(st.gas._replace(v=st.gas.v * jnp.array([1.5, 1.0, 0.7])),))
    new, _, cnt = dsmc.single_step(scene, params, st)
    v0, v1 = np.asarray(st.gas.v), np.asarray(new.gas.v)
    nudt = 0.05 * math.sqrt(np.mean(np.sum((v0 - v0.mean(0)) ** 2, 1)) / 3)  # nu = T^(1/2), n = 1
    p = 1 - math.exp(-nudt)
    assert abs(int(cnt[0, 0]) - N * p) < 5 * math.sqrt(N * p)  # binomial number of replacements
    np.testing.assert_allclose(np.sum(v1 ** 2), np.sum(v0 ** 2), rtol=1e-12)  # LE box: exact
    assert np.var(v1[:, 0]) < np.var(v0[:, 0])  # anisotropy relaxes
    # cell-level (walls) version: a huge single cell, no wall reached within the step
    scw, pw = dsmc.couette(alpha=0.5, wall_speed=0.0, length=1e6, particles=N, cells=1, dt=0.05)
    st = dsmc.init_state(scw, pw, 0)
    st = st._replace(species=(st.gas._replace(y=st.gas.y * 0.0),))
    new, _, cnt = dsmc.single_step(scw, pw, st)
    v0, v1 = np.asarray(st.gas.v), np.asarray(new.gas.v)
    T0 = np.mean(np.sum((v0 - v0.mean(0)) ** 2, 1)) / 3
    nudt = 0.05 * math.sqrt(T0)  # density 1 in the single cell
    E0 = np.sum((v0 - v0.mean(0)) ** 2)
    E1 = np.sum((v1 - v1.mean(0)) ** 2)
    sig_E = math.sqrt(3 * N * nudt) / (1.5 * N)
    zdt = 0.25 * nudt * math.exp(-0.25 * nudt / 4)  # zeta dt, zeta at the stage midpoint (centred)
    assert abs(E1 / E0 - math.exp(-zdt)) < 4 * sig_E
    np.testing.assert_allclose(v1.mean(0), v0.mean(0), atol=4 * math.sqrt(2 * T0 * N * nudt) / N)


def test_run_couette_is_measure_of_simulate_of_couette(ens, ens_m):
    """One unit convention: the same keywords are the same run in couette and run_couette
    (measure(simulate(*couette(**kw), ...)) == run_couette(**kw, ...), bit for bit)."""
    m = dsmc.run_couette(**ENS_KW, **ENS_RUN)
    for k in ("a", "gamma", "eta", "chi", "cov_a_chi"):
        assert np.array_equal(np.asarray(getattr(m, k)), np.asarray(getattr(ens_m, k))), k
    assert all(np.array_equal(a, b) for a, b in zip(m.params, ens.params))
    assert m.scene == ens.scene


def test_run_couette_units():
    """Simulation units in every entry point (length = L_sim, dt in 1/nu(n=1, T=1)); only
    U_w/T_w^½ matters: scaling T_w by 4, U_w by 2 and dt by 1/2 (members of one ensemble, same
    key) gives the same reduced results (exactly: powers of two)."""
    key = jnp.stack([jax.random.key(2), jax.random.key(2)])
    m = dsmc.run_couette(alpha=0.5, wall_speed=[4.0, 8.0], wall_temperature=[1.0, 4.0], dt=[0.01, 0.005],
                         length=8.0, particles=2000, cells=20, mass_ratio=2.0,
                         steps=300, blocks=3, key=key)
    np.testing.assert_allclose(m.params.length, 8.0)
    np.testing.assert_allclose(m.params.dt, [0.01, 0.005])
    assert m.chi.shape == (2,)  # a scalar mass_ratio: scalar impurity fields per member
    for k in ("a", "gamma", "eta", "N", "M", "Pyy", "chi", "eta1"):
        v = np.asarray(getattr(m, k))
        assert v[1] == pytest.approx(v[0], rel=1e-9, abs=1e-12), k
    assert dsmc.MEAN_FREE_PATH == pytest.approx(math.sqrt(2.0))


def test_measurement_is_the_theory_dialect(ens, ens_m):
    """Field names are those of GasSolution / ImpuritySolution (+ _err); the pytree carries what a
    fit needs (a, γ, χ with errors, a–γ and a–χ jackknife covariances, the run's parameters)."""
    m = ens_m
    gas_names = set(jc.GasSolution._fields) & set(dsmc.GAS_FIELDS)
    assert gas_names == set(dsmc.GAS_FIELDS)
    # the Measurement's fields are generated from the two lists and the suffixes (one source of truth)
    names = {f.name for f in dataclasses.fields(dsmc.Measurement)}
    measured = {k + s for k in dsmc.GAS_FIELDS + dsmc.IMPURITY_FIELDS for s in ("", "_err", "_neff", "_ens_err")}
    assert names - measured == {"cov_a_gamma", "cov_a_chi", "cov_gamma_chi", "p_spread", "du_max", "n_ratio_spread",
                                "chi_spread", "replicates", "params", "scene", "run", "velocity_histograms"}
    assert measured <= names
    assert set(dsmc.IMPURITY_FIELDS) <= set(jc.ImpuritySolution._fields)
    assert m.a.shape == (2,) and m.chi.shape == (2, 1) and m.cov_a_chi.shape == (2, 1)
    assert m.replicates["chi"].shape == (2, ENS_RUN["blocks"], 1)
    np.testing.assert_allclose(m.covariance("a", "gamma"), m.cov_a_gamma)
    assert np.all(np.abs(m.cov_a_gamma) <= m.a_err * m.gamma_err * (1 + 1e-12))  # Cauchy–Schwarz
    np.testing.assert_allclose(m.covariance("a", "a"), m.a_err ** 2)
    leaves = jax.tree_util.tree_leaves(m)
    assert all(isinstance(x, np.ndarray) for x in leaves)
    one = m.member(0)
    assert one.a.shape == () and one.scene == ens.scene and one.params.mass_ratio.shape == (1,)
    json.dumps(m.to_dict())
    assert m.rows()[0]["chi"] == pytest.approx(float(m.chi[0, 0]))


def test_lees_edwards_usf_reproduces_threshold_rheology():
    """Homogeneous Lees–Edwards USF, gk, alpha = 0.5 (docs/theory.md §5.3, §9.6). Tolerance: 5 jackknife
    errors plus 0.5 % for the O(Δt²) splitting error at ν Δt = 0.02 (the spec's own 4×10⁴-particle
    USF check agrees with the theory to 0.07 % (a), 0.8 % (N), 0.6 % (η*))."""
    m = dsmc.run_usf(alpha=0.5, particles=5000, steps=2000, dt=0.02, key=11, blocks=10)
    # one unit convention: the same keywords are the same run in usf and run_usf (transient: steps // 4)
    m2 = dsmc.measure(dsmc.simulate(*dsmc.usf(alpha=0.5, particles=5000, dt=0.02), key=11, steps=2000,
                                    transient=500, blocks=10))
    assert all(np.array_equal(getattr(m, k), getattr(m2, k)) for k in ("a", "eta", "N", "Pyy"))
    for k, ref in USF_REF.items():
        v, e = float(getattr(m, k)), float(getattr(m, k + "_err"))
        assert abs(v - ref) < 5 * e + 0.005 * ref, (k, v, e, ref)
    assert abs(float(m.M)) < 5 * float(m.M_err) + 0.005


# --------------------------------------------------------------------------------- slow validation
@pytest.mark.slow
def test_usf_relaxes_to_threshold_from_a_sheared_start():
    """Starting at a = 1.0 (hotter steady state), T evolves until a -> a_th (5 jackknife errors +
    0.5 % for the time step, as above)."""
    m = dsmc.run_usf(alpha=0.5, shear_rate=1.0, particles=20_000, steps=8000, transient=4000,
                     dt=0.02, key=5)
    assert abs(float(m.a) - A_TH) < 5 * float(m.a_err) + 0.005 * A_TH
    assert abs(float(m.N) - 0.6) < 5 * float(m.N_err) + 0.005 * 0.6


# DSMC − theory of the spec's B2 validation run (docs/theory.md §9.5; 4×10⁴ particles per species,
# 4×10⁴ steps): the size of the finite-N/Δt/cell and Knudsen effects on these quantities.
B2_SPEC_OFFSET = {"gamma": 0.0010, "eta": 0.007, "N": 0.011, "M": 0.001, "Pyy": 0.004,
                  "kappa": 0.009, "phi": 0.03, "chi": 0.011, "eta1": 0.007, "N1": 0.014, "M1": 0.003}


@pytest.mark.slow
def test_couette_b2_agrees_with_theory():
    """Couette, gk, α = α12 = 0.5, μ = 2, L = 8, U_w = 20 (run B2 of docs/theory.md §9.5) at reduced
    size, against the theory evaluated here at the measured a (solve_gas / solve_impurity).
    Tolerance per quantity: 4 jackknife errors of (DSMC − theory at the measured a) — which carry
    the error of a and its correlation with the quantity — plus the DSMC − theory offset of the
    spec's own B2 run (B2_SPEC_OFFSET)."""
    m = dsmc.run_couette(alpha=0.5, wall_speed=20.0, length=8.0, particles=20_000,
                         steps=10_000, mass_ratio=2.0, key=3)
    assert abs(float(m.a) - 1.0614) < 4 * float(m.a_err) + 0.005  # the spec's B2 a, 0.5 % Knudsen
    c = dsmc.compare_with_theory(m)
    for k, off in B2_SPEC_OFFSET.items():
        d, e = float(np.ravel(c.difference[k])[0]), float(np.ravel(c.difference_err[k])[0])
        assert abs(d) < 4 * e + off, (k, float(np.ravel(c.measured[k])[0]), float(np.ravel(c.theory[k])[0]), e)
    assert float(m.p_spread) < 0.03
