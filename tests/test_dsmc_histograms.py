"""Opt-in DSMC velocity histograms (issues 20, 25; jaxcouette.dsmc.histograms).

The exact check (issue 25): an elastic channel at rest with diffuse walls at T_w is in equilibrium,
so every species' reduced velocity is exactly the unit Gaussian. Hard spheres have that
equilibrium exactly; the BGK-type model's DSMC does not (its replacements are drawn with the
cells' instantaneous sample moments: heavier tails and T below T_w by O(1/N_c), README_DSMC
"Velocity histograms"), so the exact test is a hard-sphere channel. With N_c = 25 particles per
cell the per-cell ("cell") reduction of issue 20 puts the density at |c| = 3.8 at ~0.65 of the
Gaussian; the run-averaged ("run") reduction must give the Gaussian in every bin.
"""
import math
import warnings

import numpy as np
import pytest

from jaxcouette import dsmc
from jaxcouette.dsmc.histograms import (FRAME_COLUMNS, HistogramSettings, frame_cells, histogram_settings,
                                        histogram_width, window_cells)


def _normal_bin_average(edges):
    """Exact bin averages of the standard normal density."""
    cdf = np.array([0.5 * (1 + math.erf(e / math.sqrt(2))) for e in edges])
    return np.diff(cdf) / np.diff(edges)


def _chi2(edges, dens, err, ref, cmax):
    centre = 0.5 * (edges[1:] + edges[:-1])
    keep = (np.abs(centre) <= cmax) & (err > 0)
    r = (dens - ref)[keep] / err[keep]
    return float(np.sum(r * r)), int(keep.sum())


def _pulls(h, cmax=4.0, cmax_2d=2.5):
    """Pulls (density − unit Gaussian)/error of every bin with |c| <= cmax of every species'
    c_x, c_y, c_z histograms and of the 2-D ones (|c_x|, |c_y| <= cmax_2d)."""
    out = []
    for sp in h.values():
        for k in "xyz":
            e, d, err = sp[k]
            c = 0.5 * (e[1:] + e[:-1])
            keep = (np.abs(c) <= cmax) & (err > 0)
            out.append(((d - _normal_bin_average(e)) / np.where(err > 0, err, 1.0))[keep])
        ex, ey, d2, e2 = sp["xy"]
        ref = np.outer(_normal_bin_average(ex), _normal_bin_average(ey))
        c = 0.5 * (ex[1:] + ex[:-1])
        keep = (np.abs(c)[:, None] <= cmax_2d) & (np.abs(c)[None, :] <= cmax_2d) & (e2 > 0)
        out.append(((d2 - ref) / np.where(e2 > 0, e2, 1.0))[keep])
    return np.concatenate(out)


#: elastic hard-sphere channel at rest, diffuse walls at T_w = 1: gas + tracers μ = 2 and 0.5 (α12 = 1),
#: N_c = 25 particles per cell of each species; Δt = 0.2 (equilibrium: every Δt is exact) sampled every
#: 2nd step, so that consecutive samples are ~0.4 collision times apart
EQUILIBRIUM = dict(alpha=1.0, wall_speed=0.0, length=4.0, particles=500, cells=20, mass_ratio=(2.0, 0.5),
                   dt=0.2, sample_every=2, collisions="hard_spheres")
EQ_HIST = dict(bins=30, bins_2d=8, window=1.0)
EQ_RUN = dict(key=3, steps=4000, transient=100, blocks=64)


def _measure(r):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", dsmc.ShortRunWarning)
        return dsmc.measure(r)


@pytest.fixture(scope="module")
def equilibrium():
    """The hard-sphere equilibrium channel with histograms ("run" reduction) and the same run without."""
    scene, params = dsmc.couette(velocity_histograms=EQ_HIST, **EQUILIBRIUM)
    on = dsmc.simulate(scene, params, **EQ_RUN)
    scene0, params0 = dsmc.couette(**EQUILIBRIUM)
    off = dsmc.simulate(scene0, params0, **EQ_RUN)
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
    assert histogram_settings(True).reduction == "run"
    assert histogram_settings({"reduction": "cell"}).reduction == "cell"
    for bad in ({"bins": 0}, {"range": -1.0}, {"window": 0.0}, {"nbins": 3}, "yes", {"reduction": "mean"}):
        with pytest.raises(ValueError, match="velocity_histograms"):
            dsmc.Scene(particles=10, velocity_histograms=bad)
    # a scene stored before the "run" reduction existed (no "reduction" entry) was reduced per cell
    d = s.to_dict()
    del d["velocity_histograms"]["reduction"]
    assert dsmc.Scene.from_dict(d).velocity_histograms.reduction == "cell"
    # frame columns: the window and one neighbour on each side, 5 sums per cell ("run" only)
    s100 = dsmc.Scene(particles=10, cells=100, velocity_histograms=True)
    assert frame_cells(s100) == (39, 61)
    assert histogram_width(s100) == HistogramSettings().counts_width + FRAME_COLUMNS * 22
    s_cell = dsmc.Scene(particles=10, cells=100, velocity_histograms={"reduction": "cell"})
    assert frame_cells(s_cell) == (0, 0) and histogram_width(s_cell) == HistogramSettings().counts_width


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
    m = _measure(on)
    h = m.velocity_histograms
    assert set(h) == {"gas", "impurity0", "impurity1"}
    for sp in h.values():
        for k in "xyz":
            e, d, err = sp[k]
            assert e.shape == (31,) and d.shape == err.shape == (30,)
            assert np.sum(d * np.diff(e)) == pytest.approx(1.0, abs=1e-12)
            assert np.all(err >= 0) and np.all(np.isfinite(err))
            assert sp["neff"][k].shape == sp["tau"][k].shape == sp["too_short"][k].shape == (30,)
        ex, ey, d2, e2 = sp["xy"]
        assert ex.shape == ey.shape == (9,) and d2.shape == e2.shape == (8, 8)
        assert np.sum(d2) * np.diff(ex)[0] * np.diff(ey)[0] == pytest.approx(1.0, abs=1e-12)
    # window = 1: every particle of every sampling step is counted, except at the first sampling
    # step of the run (no earlier moments to reduce it with)
    counts = on.histograms["gas"]
    K0 = on.scene.velocity_histograms.counts_width
    assert counts.shape == (64, histogram_width(on.scene)) == (64, K0 + FRAME_COLUMNS * 20)
    steps = 64 * on.samples_per_block
    assert counts[:, K0 - 1].sum() == 500 * (steps - 1)
    assert np.all(counts[:, :30].sum(1) <= counts[:, K0 - 1])
    # the frame columns: the cumulative cell sums of every sampling step so far, carried from block
    # to block — their counts are those of the moment sums (the particles of each cell)
    frame = counts[:, K0:].reshape(64, 20, FRAME_COLUMNS)
    n_cells = on.sums["gas"][:, :, on.columns.index("1")]  # (blocks, cells)
    np.testing.assert_allclose(frame[..., 0], np.cumsum(n_cells, 0))
    # saved and loaded with the result
    on.save(tmp_path / "r.npz")
    back = dsmc.load_result(tmp_path / "r.npz")
    np.testing.assert_array_equal(back.histograms["gas"], counts)


def test_checkpoint_resume_keeps_the_counts(equilibrium, tmp_path, monkeypatch):
    """A run killed after its first restart file, resumed: the same histogram counts bit for bit
    (the frame columns — the run-averaged moments the counts are reduced with — included)."""
    on, _ = equilibrium
    ck = tmp_path / "h.ckpt.npz"
    write = dsmc.checkpoint.write_checkpoint

    def write_then_die(path, run):
        write(path, run)
        raise KeyboardInterrupt("killed after the first restart file")

    run = dict(EQ_RUN, chunk_steps=1000, checkpoint=ck, checkpoint_every_steps=1000)
    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write_then_die)
    with pytest.raises(KeyboardInterrupt):
        dsmc.simulate(on.scene, on.params, **run)
    monkeypatch.setattr(dsmc.checkpoint, "write_checkpoint", write)
    assert 100 < dsmc.load_checkpoint(ck).position < 4000
    back = dsmc.simulate(on.scene, on.params, **run)
    for k in on.histograms:
        np.testing.assert_array_equal(back.histograms[k], on.histograms[k])


def test_equilibrium_is_exactly_maxwellian(equilibrium):
    """The exact check: the hard-sphere channel at rest (N_c = 25 per species) gives the unit
    Gaussian in every bin of every species (gas, μ = 2, μ = 0.5) and component to |c| = 4, and in
    the 2-D (c_x, c_y) bins to |c| = 2.5: χ²/dof <= 1.3 over the 210 bins and no bin beyond 4.5σ.
    (Issue 20's per-cell reduction of the same particles: χ²/dof ≈ 10, bins at 6–8σ — the slow
    test below.)"""
    on, _ = equilibrium
    z = _pulls(_measure(on).velocity_histograms)
    assert z.size == 3 * (3 * 20 + 36)
    assert np.mean(z * z) <= 1.3 and np.max(np.abs(z)) < 4.5, (np.mean(z * z), np.max(np.abs(z)))


@pytest.mark.slow
@pytest.mark.parametrize("nc", [25, 50, 100])
def test_equilibrium_at_25_50_100_particles_per_cell(nc):
    """The exact check with 4–8× the statistics of the default-tier one at N_c = 25, 50, 100 (gas and
    both tracers, unit Gaussian in every bin to |c| = 4); and the power of the check: issue 20's
    per-cell reduction of the same particles (the same key: histograms never change the
    trajectory) fails it by far at N_c = 25, 50 and still fails it at 100 (tails −10 % at |c| ≈ 3.8)."""
    kw = dict(EQUILIBRIUM, particles=25 * 20 if nc == 25 else nc * 20)
    run = dict(EQ_RUN, steps={25: 16_000, 50: 12_000, 100: 12_000}[nc])
    pulls = {}
    for red in ("run", "cell"):
        scene, params = dsmc.couette(velocity_histograms=dict(EQ_HIST, reduction=red), **kw)
        pulls[red] = _pulls(_measure(dsmc.simulate(scene, params, **run)).velocity_histograms)
    chi2 = {k: float(np.mean(v * v)) for k, v in pulls.items()}
    print(f"N_c = {nc}: chi2/dof run {chi2['run']:.2f}, cell {chi2['cell']:.2f}; "
          f"max |pull| run {np.max(np.abs(pulls['run'])):.1f}, cell {np.max(np.abs(pulls['cell'])):.1f}")
    assert chi2["run"] <= 1.3 and np.max(np.abs(pulls["run"])) < 4.5, chi2
    assert chi2["cell"] > 2.0, chi2


@pytest.mark.slow  # 6 s; the Couette histograms stay
def test_ensemble_and_usf_and_hard_spheres():
    # Lees–Edwards box (whole box), an ensemble of two, both operators: shapes and normalisation
    scene, params = dsmc.usf(alpha=0.9, particles=1000, velocity_histograms={"bins": 20, "bins_2d": 8})
    on = dsmc.simulate(scene, params, key=0, steps=200, transient=40, blocks=8)
    m = _measure(on)
    e, d, err = m.velocity_histograms["gas"]["y"]
    assert d.shape == (20,) and np.sum(d * np.diff(e)) == pytest.approx(1.0)
    # the kinetic model with histograms: the same particles and moment sums as without
    off = dsmc.simulate(*dsmc.usf(alpha=0.9, particles=1000), key=0, steps=200, transient=40, blocks=8)
    np.testing.assert_array_equal(on.sums["gas"], off.sums["gas"])
    np.testing.assert_array_equal(np.asarray(on.state.gas.v), np.asarray(off.state.gas.v))
    scene, params = dsmc.couette(alpha=[0.9, 0.9], wall_speed=1.0, length=4.0, particles=1000, cells=10,
                                 collisions="hard_spheres", velocity_histograms=True)
    with pytest.warns(dsmc.ShortRunWarning):
        m = dsmc.measure(dsmc.simulate(scene, params, key=0, steps=200, transient=40, blocks=8))
    e, d, err = m.velocity_histograms["gas"]["x"]
    assert e.shape == (2, 61) and d.shape == (2, 60)
    np.testing.assert_allclose(np.sum(d * np.diff(e), -1), 1.0)
    assert m.member(1).velocity_histograms["gas"]["x"][1].shape == (60,)
