"""Opt-in DSMC velocity histograms (issue 20; jaxcouette.dsmc.histograms)."""
import math

import numpy as np
import pytest

import jaxcouette as jc
from jaxcouette import dsmc
from jaxcouette.dsmc.histograms import HistogramSettings, histogram_settings, window_cells


def _normal_bin_average(edges):
    """Exact bin averages of the standard normal density."""
    cdf = np.array([0.5 * (1 + math.erf(e / math.sqrt(2))) for e in edges])
    return np.diff(cdf) / np.diff(edges)


def _chi2(edges, dens, err, ref, cmax):
    centre = 0.5 * (edges[1:] + edges[:-1])
    keep = (np.abs(centre) <= cmax) & (err > 0)
    r = (dens - ref)[keep] / err[keep]
    return float(np.sum(r * r)), int(keep.sum())


@pytest.fixture(scope="module")
def equilibrium():
    """Elastic Couette channel at rest (equilibrium at T_w), histograms on; and the same run off."""
    # dt = 0.1: 120 collision times sampled, so that the blocks are nearly independent (with dt = 0.01
    # the run was shorter than the correlation time and the block errors too small: chi2/dof ~ 3)
    kw = dict(alpha=1.0, wall_speed=0.0, length=4.0, particles=2000, cells=20, mass_ratio=2.0,
              impurity_particles=1000, dt=0.1)
    scene, params = dsmc.couette(velocity_histograms=True, **kw)
    on = dsmc.simulate(scene, params, key=3, steps=1600, transient=400, blocks=64)
    scene0, params0 = dsmc.couette(**kw)
    off = dsmc.simulate(scene0, params0, key=3, steps=1600, transient=400, blocks=64)
    return on, off


def test_settings_and_scene():
    assert dsmc.Scene(particles=10).velocity_histograms is None
    assert "velocity_histograms" not in dsmc.Scene(particles=10).to_dict()
    s = dsmc.Scene(particles=10, velocity_histograms=True)
    assert s.velocity_histograms == HistogramSettings()
    assert dsmc.Scene.from_dict(s.to_dict()) == s
    assert histogram_settings({"bins": 30}).bins == 30
    assert window_cells(dsmc.Scene(particles=10, cells=100, velocity_histograms=True)) == (40, 60)
    assert window_cells(dsmc.Scene(particles=10, cells=5, velocity_histograms=True)) == (2, 3)
    for bad in ({"bins": 0}, {"range": -1.0}, {"window": 0.0}, {"nbins": 3}, "yes"):
        with pytest.raises(ValueError, match="velocity_histograms"):
            dsmc.Scene(particles=10, velocity_histograms=bad)


def test_off_by_default_and_stream_unchanged(equilibrium):
    on, off = equilibrium
    assert off.histograms is None
    assert dsmc.measure(off).velocity_histograms is None
    # histograms on: the particles and every moment sum are bit-identical to the run without
    for k in off.sums:
        np.testing.assert_array_equal(on.sums[k], off.sums[k])
    np.testing.assert_array_equal(np.asarray(on.state.gas.v), np.asarray(off.state.gas.v))


def test_shapes_and_normalisation(equilibrium, tmp_path):
    on, _ = equilibrium
    h = dsmc.measure(on).velocity_histograms
    assert set(h) == {"gas", "impurity0"}
    for sp in h.values():
        for k in "xyz":
            e, d, err = sp[k]
            assert e.shape == (61,) and d.shape == err.shape == (60,)
            assert np.sum(d * np.diff(e)) == pytest.approx(1.0, abs=1e-12)
            assert np.all(err >= 0) and np.all(np.isfinite(err))
        ex, ey, d2, e2 = sp["xy"]
        assert ex.shape == ey.shape == (41,) and d2.shape == e2.shape == (40, 40)
        assert np.sum(d2) * np.diff(ex)[0] * np.diff(ey)[0] == pytest.approx(1.0, abs=1e-12)
    # every count of the window is a particle of the central 20 % cells (4 of 20 cells)
    counts = on.histograms["gas"]
    assert counts.shape == (64, 3 * 60 + 40 * 40 + 1)
    total = counts[:, -1].sum()
    assert 0.15 * 2000 * 64 * on.samples_per_block < total < 0.25 * 2000 * 64 * on.samples_per_block
    assert np.all(counts[:, :60].sum(1) <= counts[:, -1])
    # saved and loaded with the result
    on.save(tmp_path / "r.npz")
    back = dsmc.load_result(tmp_path / "r.npz")
    np.testing.assert_array_equal(back.histograms["gas"], counts)


def test_checkpoint_resume_keeps_the_counts(equilibrium, tmp_path, monkeypatch):
    """A run killed after its first restart file, resumed: the same histogram counts bit for bit."""
    on, _ = equilibrium
    ck = tmp_path / "h.ckpt.npz"
    write = dsmc.checkpoint.write_checkpoint

    def write_then_die(path, run):
        write(path, run)
        raise KeyboardInterrupt("killed after the first restart file")

    run = dict(key=3, steps=1600, transient=400, blocks=64, chunk_steps=500, checkpoint=ck,
               checkpoint_every_steps=500)
    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write_then_die)
    with pytest.raises(KeyboardInterrupt):
        dsmc.simulate(on.scene, on.params, **run)
    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write)
    assert 400 < dsmc.load_checkpoint(ck).position < 1600
    back = dsmc.simulate(on.scene, on.params, **run)
    for k in on.histograms:
        np.testing.assert_array_equal(back.histograms[k], on.histograms[k])


def test_equilibrium_is_maxwellian(equilibrium):
    on, _ = equilibrium
    h = dsmc.measure(on).velocity_histograms
    for name in ("gas", "impurity0"):
        for k in "xyz":
            e, d, err = h[name][k]
            chi2, dof = _chi2(e, d, err, _normal_bin_average(e), 3.5)
            # generous: chi2/dof of 35 bins has sd ~0.24; the block errors are themselves noisy
            assert 0.3 < chi2 / dof < 2.5, (name, k, chi2, dof)
        ex, ey, d2, e2 = h[name]["xy"]
        ref = np.outer(_normal_bin_average(ex), _normal_bin_average(ey))
        c = 0.5 * (ex[1:] + ex[:-1])
        keep = (np.abs(c)[:, None] <= 2.5) & (np.abs(c)[None, :] <= 2.5) & (e2 > 0)
        r = ((d2 - ref) / np.where(e2 > 0, e2, 1.0))[keep]
        assert 0.3 < np.mean(r * r) < 2.5


@pytest.mark.slow  # 6 s; the Couette histograms stay
def test_ensemble_and_usf_and_hard_spheres():
    # Lees–Edwards box (whole box), an ensemble of two, both operators: shapes and normalisation
    scene, params = dsmc.usf(alpha=0.9, particles=1000, velocity_histograms={"bins": 20, "bins_2d": 8})
    m = dsmc.measure(dsmc.simulate(scene, params, key=0, steps=200, transient=40, blocks=8))
    e, d, err = m.velocity_histograms["gas"]["y"]
    assert d.shape == (20,) and np.sum(d * np.diff(e)) == pytest.approx(1.0)
    scene, params = dsmc.couette(alpha=[0.9, 0.9], wall_speed=1.0, length=4.0, particles=1000, cells=10,
                                 collisions="hard_spheres", velocity_histograms=True)
    with pytest.warns(dsmc.ShortRunWarning):
        m = dsmc.measure(dsmc.simulate(scene, params, key=0, steps=200, transient=40, blocks=8))
    e, d, err = m.velocity_histograms["gas"]["x"]
    assert e.shape == (2, 61) and d.shape == (2, 60)
    np.testing.assert_allclose(np.sum(d * np.diff(e), -1), 1.0)
    assert m.member(1).velocity_histograms["gas"]["x"][1].shape == (60,)


def _theory_bin_average(edges, **kw):
    """Bin averages of jc.velocity_marginal (8-point Gauss–Legendre per bin)."""
    x, w = np.polynomial.legendre.leggauss(8)
    lo, hi = edges[:-1], edges[1:]
    c = 0.5 * (hi + lo)[:, None] + 0.5 * (hi - lo)[:, None] * x[None, :]
    phi = np.asarray(jc.velocity_marginal(c, **kw))
    return 0.5 * np.sum(phi * w, axis=1)


@pytest.mark.slow
def test_kinetic_model_b2_against_theory():
    """BGK DSMC at a B2-like state vs the exact marginals at the measured a (issue 20).
    Measured (one run, 2 cores): see README_DSMC.md, "Velocity histograms"."""
    m = dsmc.run_couette(alpha=0.5, wall_speed=20.0, length=8.0, particles=10_000, steps=10_000, cells=50,
                         mass_ratio=2.0, key=7, velocity_histograms=True)
    a = float(m.a)
    out = {}
    for name, extra in (("gas", {}), ("impurity0", {"mass_ratio": 2.0})):
        for k in "xy":
            e, d, err = m.velocity_histograms[name][k]
            ref = _theory_bin_average(e, component=k, a=a, alpha=0.5, **extra)
            chi2, dof = _chi2(e, d, err, ref, 3.5)
            out[(name, k)] = chi2 / dof
    print("chi2/dof:", {f"{n}.{k}": round(v, 3) for (n, k), v in out.items()}, "a =", a)
    # the gas (the brief's check; bound set before the run): measured 1.16 (x), 1.44 (y). The
    # tracer is printed, not asserted: its c_x gave 3.9 (open, README_DSMC.md)
    for k in "xy":
        assert out[("gas", k)] < 3.0
