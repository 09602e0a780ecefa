"""Tests of the inelastic-hard-sphere DSMC (``collisions="hard_spheres"``) and of ``dsmc.run_hcs``.

References that do not come from the kinetic model (hard-coded or computed here; the package never
reads the spec at run time):

* HCS cooling rate, first Sonine approximation: ζ* = (5/12)(1 − α²)(1 + 3a2/16), with the van Noije
  & Ernst cumulant a2 = 16(1−α)(1−2α²)/(9 + 24d − α(41 − 8d) + 30(1−α)α²), d = 3 (written out
  again below, independently of ``dsmc.sonine_a2``);
* tracer HCS temperature ratio, Maxwellian approximation (Garzó & Dufty): the root χ of
  ζ_gas = ζ_tracer with the local-equilibrium cooling rates of inelastic hard spheres
  (docs/theory.md §1.2: ζ12 ∝ ((1+ω)/2)² v12 μ21 (1+α12)[2 − μ21(1+α12)(1 + μ/χ)], ζ2 ∝ (1 − α²));
  1.4453 at μ = 2 and 0.7520 at μ = 0.5 for α = α12 = 0.5, ω = 1.
"""
import json
import math

import jax
import numpy as np
import pytest
from scipy.optimize import brentq

import jaxcouette as jc
from jaxcouette import dsmc


def sonine_a2(alpha, d=3):
    return 16 * (1 - alpha) * (1 - 2 * alpha**2) / (9 + 24 * d - alpha * (41 - 8 * d)
                                                     + 30 * (1 - alpha) * alpha**2)


def sonine_zeta(alpha):
    return 5 / 12 * (1 - alpha**2) * (1 + 3 * sonine_a2(alpha) / 16)


def chi_maxwellian(*, alpha, alpha12, mu, omega=1.0):
    mu21 = 1 / (1 + mu)

    def f(chi):
        tracer = ((1 + omega) / 2) ** 2 * math.sqrt(2 * (1 + chi / mu)) * mu21 * (1 + alpha12) * (
            2 - mu21 * (1 + alpha12) * (1 + mu / chi))
        return tracer - (1 - alpha**2)

    return brentq(f, 0.05, 20.0, xtol=1e-14)


def test_reference_values():
    assert chi_maxwellian(alpha=0.5, alpha12=0.5, mu=2.0) == pytest.approx(1.4453358690, abs=1e-9)
    assert chi_maxwellian(alpha=0.5, alpha12=0.5, mu=0.5) == pytest.approx(0.7520, abs=1e-4)
    assert dsmc.sonine_a2(0.5) == pytest.approx(sonine_a2(0.5), rel=1e-14)
    assert dsmc.sonine_zeta_star(0.7) == pytest.approx(sonine_zeta(0.7), rel=1e-14)


# ------------------------------------------------------------------------------ HCS (fast)
@pytest.fixture(scope="module")
def hcs():
    """α = α12 = 0.5, two tracers (μ = 2 and 0.5, ω = 1) sharing one gas; 4000 particles each."""
    return dsmc.run_hcs(alpha=0.5, particles=4000, steps=2100, transient=600, blocks=10, key=0,
                        mass_ratio=(2.0, 0.5), alpha12=0.5)


def test_hcs_cooling_rate(hcs):
    # tolerance from the error bar: 4 jackknife standard errors (the statistical part; ~0.5 %
    # at this size) plus 1 % for the first-Sonine truncation and the O(Δt) step error
    z0 = sonine_zeta(0.5)
    assert abs(hcs.zeta_star - z0) < 4 * hcs.zeta_star_err + 0.01 * z0, (hcs.zeta_star, hcs.zeta_star_err)
    assert hcs.zeta_star_err < 0.01 * z0
    # a2: positive and near the Sonine value 0.0525 (published DSMC at α = 0.5: 0.04–0.05);
    # 4 standard errors + 0.02 for the Sonine truncation
    assert hcs.a2 > 0
    assert abs(hcs.a2 - sonine_a2(0.5)) < 4 * hcs.a2_err + 0.02, (hcs.a2, hcs.a2_err)


def test_hcs_tracer_temperature_ratio(hcs):
    # Maxwellian approximation vs DSMC: a few per cent at most (the deviation is the physics of
    # the non-Gaussian tracer distribution), plus 4 standard errors
    for j, mu in enumerate((2.0, 0.5)):
        ref = chi_maxwellian(alpha=0.5, alpha12=0.5, mu=mu)
        assert abs(hcs.chi[j] - ref) < 0.03 * ref + 4 * hcs.chi_err[j], (mu, hcs.chi[j], hcs.chi_err[j], ref)


def test_hcs_bgk_is_exact_and_preset_independent():
    """The kinetic model's HCS is an exact Maxwellian with ζ* = (5/12)(1 − α²) in either preset.
    The BGK step cools by exactly exp(−ζ_c Δt) with ζ_c = z ν at the stage midpoint
    (ν_c = ν(T0) e^{−z ν Δt/4}, T0 = 1 held by the rescaling), and run_hcs reads ζ at the step's
    start temperature, so it returns (5/12)(1 − α²) e^{−z Δt/4} (the sample's T0 = 1 ± N^{-1/2}
    moves this by ~2e-5, a tenth of the centring factor's 1e-3)."""
    for model in ("gk", "viscosity"):
        r = dsmc.run_hcs(alpha=0.6, particles=500, steps=40, transient=10, blocks=3, key=1,
                         collisions="bgk", model=model)
        z = float(jc.zeta_over_nu(0.6, model=model))
        assert r.zeta_star == pytest.approx(5 / 12 * (1 - 0.36) * math.exp(-z * 0.02 / 4), rel=1e-4)


def test_hcs_reproducible_chunking_and_no_recompilation(hcs):
    kw = dict(alpha=0.5, particles=1000, steps=120, transient=20, blocks=4, mass_ratio=2.0)
    r1 = dsmc.run_hcs(key=3, **kw)
    r2 = dsmc.run_hcs(key=3, chunk_steps=7, **kw)
    r3 = dsmc.run_hcs(key=4, **kw)
    assert np.array_equal(r1.block_values, r2.block_values)
    assert not np.array_equal(r1.block_values, r3.block_values)
    # new values of α, α12, μ, ω reuse the compiled program
    with dsmc.CompileCounter() as cc:
        r4 = dsmc.run_hcs(key=5, tables=r1.budgets, **dict(kw, alpha=0.8, mass_ratio=3.0),
                          alpha12=0.7, size_ratio=1.3)
    assert cc.count == 0, cc.count
    assert 0 < r4.zeta_star < 0.3


# ------------------------------------------------- HCS on the one driver: ensembles, histograms, ...
HCS_ENS = dict(alpha=[0.6, 0.8], collisions="bgk", particles=500, steps=80, transient=16, blocks=32, key=1,
               velocity_histograms=True)


@pytest.fixture(scope="module")
def hcs_ensemble():
    """Two BGK HCS members (α = 0.6, 0.8) in one program, with velocity histograms."""
    return dsmc.run_hcs(**HCS_ENS, return_result=True)


def test_hcs_ensemble_members_are_their_own_hcs(hcs_ensemble):
    """An ensemble of α values runs as one program (simulate's ensemble axis): each member's ζ* is
    its own α's exact BGK value (5/12)(1 − α²) e^{−z Δt/4} (see the test above; rel. 1e-4)."""
    h, res = hcs_ensemble
    assert res.scene.hcs and res.params.ensemble_shape == (2,) and res.hcs.shape == (2, 32, 3)
    assert h.zeta_star.shape == h.a2.shape == h.zeta_star_err.shape == (2,) and h.block_values.shape == (2, 32, 2)
    for i, a in enumerate(HCS_ENS["alpha"]):
        z = float(jc.zeta_over_nu(a, model="gk"))
        assert h.zeta_star[i] == pytest.approx(5 / 12 * (1 - a * a) * math.exp(-z * 0.02 / 4), rel=1e-4)
    # the HCS reduction of a result is measure_hcs; a non-HCS result is refused by name
    again = dsmc.measure_hcs(res)
    assert np.array_equal(again.block_values, h.block_values)
    scene, params = dsmc.homogeneous_cooling(alpha=0.5, particles=500, collisions="bgk")
    assert scene.hcs and scene.lees_edwards and float(params.shear_rate) == 0.0
    with pytest.raises(ValueError, match="hcs"):
        dsmc.Scene(particles=500, hcs=True)  # walls: not a homogeneous box
    with pytest.raises(ValueError, match="shear_rate"):
        dsmc.simulate(scene, params._replace(shear_rate=np.asarray(1.0)), key=0, steps=10)


def test_hcs_velocity_histograms(hcs_ensemble):
    """velocity_histograms=True on an HCS run: every sampling step counts every particle, and the
    reduced velocities c = (v − u)/(T/m)^{1/2} of the box obey Σ|c|² = 3N, so the second moments of
    the three 1-D densities add up to 3 (1 + w²/12) (bin width w = 0.2: Sheppard's correction, whose
    statistical scatter is ~0.1 % at this size; the ±6 range cuts off 2e-9): 0.5 % here. A
    density normalised with another temperature (e.g. the gas temperature of the other end of a step,
    2 % off here) fails."""
    h, res = hcs_ensemble
    counts = res.histograms["gas"]
    total = res.scene.velocity_histograms.counts_width - 1  # the window total (then the run frame's sums)
    # N x 2 sampling steps per block; the run's very first sampling step has no run-averaged frame
    # yet (the "run" reduction), so the first block counts N
    assert counts.shape[:2] == (2, 32) and np.all(counts[:, 1:, total] == 500 * 2)
    assert np.all(counts[:, 0, total] == 500)
    g = h.velocity_histograms["gas"]
    for e in range(2):
        m2 = 0.0
        for comp in "xyz":
            edges, dens, err = (np.asarray(x)[e] for x in g[comp])
            w = edges[1] - edges[0]
            c = 0.5 * (edges[1:] + edges[:-1])
            assert np.sum(dens) * w == pytest.approx(1.0, abs=1e-12) and np.all(err >= 0)
            m2 += np.sum(dens * c * c) * w
        assert m2 == pytest.approx(3 * (1 + w * w / 12), rel=5e-3), m2


def test_hcs_checkpoint_kill_and_resume(hcs_ensemble, tmp_path, monkeypatch):
    """An HCS run killed after its first restart file is finished by the same call again: block
    values and histogram counts bit-identical to the uninterrupted run (the same program)."""
    h, res = hcs_ensemble
    ck = tmp_path / "hcs.ckpt.npz"
    write = dsmc.checkpoint.write_checkpoint

    def write_then_die(path, run):
        write(path, run)
        raise KeyboardInterrupt("killed after the first restart file")

    kw = dict(HCS_ENS, chunk_steps=20, checkpoint=ck, checkpoint_every_steps=30)
    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write_then_die)
    with pytest.raises(KeyboardInterrupt):
        dsmc.run_hcs(**kw)
    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write)
    assert 30 <= dsmc.load_checkpoint(ck).position < 80
    programs = dsmc.run.chunk_program._cache_size()
    h2, r2 = dsmc.run_hcs(**kw, return_result=True)
    assert dsmc.run.chunk_program._cache_size() == programs  # the fixture's program, no new one
    assert r2.metadata["resumed_from"]["position"] >= 30 and not ck.exists()
    assert np.array_equal(h2.block_values, h.block_values) and np.array_equal(r2.hcs, res.hcs)
    assert np.array_equal(r2.histograms["gas"], res.histograms["gas"])


@pytest.mark.slow  # a subprocess with two forced host devices compiles its own programs
def test_hcs_ensemble_over_two_devices(hcs_ensemble, tmp_path):
    """The HCS ensemble with one member per (forced host) device: the same block values as on one
    device (to rounding: XLA may partition the reductions of a batch of one differently)."""
    import os
    import pathlib
    import subprocess
    import sys

    root = pathlib.Path(__file__).resolve().parents[1]
    out = tmp_path / "dev.npz"
    code = f"""
import jax, numpy as np
jax.config.update("jax_enable_x64", True)
from jaxcouette import dsmc
assert len(jax.devices()) == 2
h, r = dsmc.run_hcs(**{HCS_ENS!r}, devices=2, return_result=True)
np.savez({str(out)!r}, devices=r.devices, hcs=r.hcs, v=np.asarray(r.state.gas.v), hist=r.histograms["gas"])
"""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=600)
    h, res = hcs_ensemble
    with np.load(out) as f:
        assert int(f["devices"]) == 2
        np.testing.assert_allclose(f["hcs"], res.hcs, rtol=1e-12)
        np.testing.assert_allclose(f["v"], np.asarray(res.state.gas.v), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(f["hist"][..., -1], res.histograms["gas"][..., -1])


# --------------------------------------------------------------------------- Couette scenes
def couette(**kw):
    args = dict(alpha=0.5, wall_speed=6.0, length=8.0, particles=1200, cells=40, dt=0.01,
                collisions="hard_spheres")
    args.update(kw)
    return dsmc.couette(**args)


RUN = dict(key=11, steps=120, transient=20, blocks=4)


@pytest.fixture(scope="module")
def hs_run():
    scene, params = couette(mass_ratio=2.0)
    return dsmc.simulate(scene, params, **RUN)


def test_same_key_same_bits_and_chunking(hs_run):
    scene, params = couette(mass_ratio=2.0)
    r2 = dsmc.simulate(scene, params, chunk_steps=13, **RUN)
    for name in scene.species:
        assert np.array_equal(hs_run.sums[name], r2.sums[name])
    r3 = dsmc.simulate(scene, params, **dict(RUN, key=12))
    assert not np.array_equal(hs_run.sums["gas"], r3.sums["gas"])


@pytest.mark.slow  # each table size is another compiled program
def test_overflowing_tables_are_redone_exactly(hs_run):
    """A smaller first table (overflow, redo with grown tables) changes no bit."""
    scene, params = couette(mass_ratio=2.0)
    r4 = dsmc.simulate(scene, params, tables=(40, 64), **RUN)
    assert np.array_equal(hs_run.state.species[1].v, r4.state.species[1].v)


def test_gas_unaffected_by_tracers(hs_run):
    scene, params = couette()
    alone = dsmc.simulate(scene, params, **RUN)
    assert np.array_equal(alone.sums["gas"], hs_run.sums["gas"])
    assert np.array_equal(alone.state.gas.v, hs_run.state.gas.v)


def test_model_changes_only_the_reduction(hs_run):
    """model= never changes the simulated system; the reductions differ by ν_gk/ν_visc = 5/3."""
    scene, params = couette(mass_ratio=2.0, model="viscosity")
    r = dsmc.simulate(scene, params, **RUN)
    assert np.array_equal(r.state.species[1].v, hs_run.state.species[1].v)
    assert np.array_equal(r.sums["impurity0"], hs_run.sums["impurity0"])
    m_gk, m_v = dsmc.measure(hs_run), dsmc.measure(r)
    assert m_gk.a / m_v.a == pytest.approx(3 / 5, rel=1e-12)
    assert m_gk.eta / m_v.eta == pytest.approx(5 / 3, rel=1e-12)
    assert m_gk.N == pytest.approx(m_v.N, rel=1e-12)
    assert np.allclose(m_gk.chi, m_v.chi, rtol=1e-12)


def test_hard_sphere_collisions_conserve_momentum_and_elastic_energy():
    scene, params = dsmc.usf(alpha=1.0, shear_rate=0.0, particles=2000, collisions="hard_spheres",
                             cells=4, dt=0.05)
    st = dsmc.init_state(scene, params, 0)
    out = jax.jit(lambda s: dsmc.single_step(scene, params, s))(st)
    v0, v1 = np.asarray(st.gas.v), np.asarray(out.state.gas.v)
    assert np.count_nonzero(np.any(v0 != v1, axis=1)) > 50  # collisions happened
    assert np.allclose(v0.sum(0), v1.sum(0), atol=1e-10)
    assert np.sum(v0**2) == pytest.approx(np.sum(v1**2), rel=1e-12)


def test_bad_input_names_the_parameter():
    with pytest.raises(ValueError, match="collisions"):
        dsmc.Scene(particles=1000, collisions="maxwell")
    with pytest.raises(ValueError, match="collisions"):
        dsmc.run_hcs(alpha=0.5, particles=1000, steps=100, key=0, collisions="hard-spheres")
    with pytest.raises(ValueError, match="particles"):  # 5 per cell
        dsmc.Scene(particles=500, cells=100, collisions="hard_spheres")
    with pytest.raises(ValueError, match="impurities"):
        dsmc.Scene(particles=5000, impurities=(200,), cells=100, collisions="hard_spheres")
    with pytest.raises(ValueError, match="particles"):
        dsmc.run_hcs(alpha=0.5, particles=100, cells=20, steps=100, key=0)
    with pytest.raises(ValueError, match="alpha12"):
        dsmc.run_hcs(alpha=0.5, particles=1000, steps=100, key=0, mass_ratio=2.0, alpha12=1.5)
    with pytest.raises(ValueError, match="size_ratio"):
        dsmc.run_hcs(alpha=0.5, particles=1000, steps=100, key=0, mass_ratio=2.0, size_ratio=-1.0)
    with pytest.raises(ValueError, match="alpha12"):
        couette(mass_ratio=2.0, alpha12=0.0)
    with pytest.raises(ValueError, match="size_ratio"):
        couette(mass_ratio=2.0, size_ratio=0.0)
    with pytest.raises(ValueError, match="alpha"):
        dsmc.run_hcs(alpha=0.0, particles=1000, steps=100, key=0)


# ------------------------------------------------------------------------------ slow validation
@pytest.mark.slow
@pytest.mark.parametrize("alpha", [0.5, 0.7, 0.8, 0.9])
def test_hcs_cooling_rate_validation(alpha):
    """ζ* within 1 % or 3 standard errors of the first-Sonine value (issue 11)."""
    r = dsmc.run_hcs(alpha=alpha, particles=20_000, steps=6000, transient=1000, blocks=10, key=2)
    z0 = sonine_zeta(alpha)
    assert abs(r.zeta_star - z0) < max(0.01 * z0, 3 * r.zeta_star_err), (alpha, r.zeta_star, r.zeta_star_err, z0)


@pytest.mark.slow
def test_elastic_viscosity_couette():
    """Elastic hard spheres at small shear: η = −P_xy/∂_y u_x against the Chapman–Enskog value
    1.016 η0 (first correction), η0 = (5/16σ²)(mT/π)^{1/2}. η* = η ν/p, and in the "gk"
    reduction ν = (5/6)(1 + α) p/η0, so η/η0 = (3/5) η*. Allowance 3 % (Knudsen layers, finite
    shear) + 3 standard errors. Measured: 1.003 ± 0.018 (40 000 particles, 12 000 steps)."""
    m = dsmc.run_couette(alpha=1.0, wall_speed=1.5, length=20.0 * dsmc.MEAN_FREE_PATH, particles=40_000, cells=100,
                         steps=12_000, key=3, collisions="hard_spheres")
    ratio = 3 / 5 * m.eta
    assert abs(ratio - 1.016) < 0.03 + 3 * 3 / 5 * m.eta_err, (ratio, m.eta_err)


@pytest.mark.slow
def test_compare_cli_writes_csv_json_figures(tmp_path):
    """`jaxcouette compare` end to end at tiny size (the numbers are not converged here)."""
    from jaxcouette.cli import main

    rc = main(["compare", "--out", str(tmp_path), "--particles", "1000", "--steps", "200",
               "--wall-speeds", "12,20", "--l-sim", "10,8"])
    assert rc == 0
    meta = json.loads((tmp_path / "comparison.json").read_text())
    assert set(meta["settings"]["summary"]) == {"bgk/gk", "hard_spheres/gk", "hard_spheres/viscosity"}
    rows = (tmp_path / "comparison.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 * 2 * 2  # (operator, reduction) x wall speeds x tracers
    for stem in ("compare_fig1a_gamma", "compare_fig1b_chi", "compare_fig2a_eta1_N1", "compare_fig2b_M1"):
        assert (tmp_path / f"{stem}.png").stat().st_size > 1000
