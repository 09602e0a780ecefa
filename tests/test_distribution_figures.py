"""``jaxcouette distributions`` and jaxcouette.distribution_figures (issue 25).

Default tier: the theory's bin averages against closed forms (the elastic equilibrium, α = 1 and
a = 0, is the Maxwellian: the unit Gaussian and its product), the histogram comparison and its
numbers on synthetic histograms whose answer is known, the CLI's argument errors. Slow tier: the
figures' run (the kinetic-model DSMC of ``jaxcouette distributions``, B2, and one more state, A2)
against the exact marginals — χ²/dof <= 1.3 for the gas and both tracers, c_x and c_y, |c| <= 4 —
and the whole command at small size (every file written).
"""
import json
import math
import types

import numpy as np
import pytest

from jaxcouette import cli
from jaxcouette import distribution_figures as D
from jaxcouette.dsmc import Scene


def _gauss_bins(edges):
    cdf = np.array([0.5 * (1 + math.erf(e / math.sqrt(2))) for e in edges])
    return np.diff(cdf) / np.diff(edges)


def test_theory_bin_averages_of_the_maxwellian():
    """α = 1, a = 0: every marginal is the unit Gaussian, the joint density its product; the bin
    averages (8-point Gauss–Legendre per bin of width 0.2; 3×3 per 2-D bin of width 0.4) reproduce
    the exact bin masses to 1e-10 (1-D) and 5e-6 (2-D, 3 nodes; measured 1.9e-6 at |c| = 4)."""
    e = np.linspace(-5, 5, 51)
    for k in "xy":
        np.testing.assert_allclose(D.theory_bin_average(e, component=k, a=0.0, alpha=1.0), _gauss_bins(e),
                                   rtol=1e-10, atol=1e-16)
    e2 = np.linspace(-4, 4, 21)
    joint = D.theory_joint_bin_average(e2, e2, a=0.0, alpha=1.0)
    np.testing.assert_allclose(joint, np.outer(_gauss_bins(e2), _gauss_bins(e2)), rtol=5e-6)


def _fake_measurement(edges, dens, err, a=0.0, alpha=1.0):
    """What compare_histogram reads from a Measurement (a, α, the scene's model and species)."""
    scene = Scene(particles=10, impurities=(10,))
    hist = {"gas": {"x": (edges, dens, err)}, "impurity0": {"x": (edges, dens, err)}}
    params = types.SimpleNamespace(alpha=np.asarray(alpha), mass_ratio=np.asarray([1.0]))
    return types.SimpleNamespace(velocity_histograms=hist, a=np.asarray(a), a_err=np.asarray(0.0),
                                 params=params, scene=scene)


def test_compare_histogram_and_numbers():
    """Exact Gaussian bins: χ² = 0, DSMC/theory = 1 at |c| = 2, 3, 4, flatness of the theory and of
    the histogram equal (3 less the binning's Sheppard term, here within 2 %); a histogram
    displaced by k errors in every bin with |c| <= 4 has χ² = k² per bin; bins without counts
    (error 0) leave the χ²; the impurity (μ = 1 at α = 1, a = 0) is the same Maxwellian."""
    e = np.linspace(-6, 6, 61)
    ref = _gauss_bins(e)
    err = 0.01 * ref + 1e-9
    m = _fake_measurement(e, ref, err)
    h = D.compare_histogram(m, "gas", "x")
    assert h.chi2 < 1e-12 and h.dof == 40
    assert all(abs(h.ratio_at(c) - 1) < 1e-9 for c in (2.0, 3.0, 4.0))
    num = D.distribution_numbers(m, components=("x",))
    for key in ("gas.c_x", "impurity0.c_x"):
        assert abs(num[key]["flatness_dsmc"] - num[key]["flatness_theory"]) < 1e-8
        assert abs(num[key]["flatness_theory"] - 3) < 0.06
    m2 = _fake_measurement(e, ref + 2 * err, err)
    h2 = D.compare_histogram(m2, "gas", "x")
    assert h2.chi2 == pytest.approx(4.0 * 40, rel=1e-6) and h2.chi2_dof == pytest.approx(4.0, rel=1e-6)
    err0 = err.copy()
    err0[30] = 0.0
    assert D.compare_histogram(_fake_measurement(e, ref, err0), "gas", "x").dof == 39


def test_cli_arguments():
    assert cli.main(["distributions", "--out", "x", "--steps", "100"]) == 2
    assert cli.main(["distributions", "--out", "x", "--particles", "0"]) == 2
    text = cli.build_parser().parse_args(["distributions", "--out", "d", "--no-hard-spheres"])
    assert text.no_hard_spheres and not text.no_negative_gamma and text.particles == 20_000


# ------------------------------------------------------------------------------------ slow tier
@pytest.mark.slow
def test_figures_run_against_the_exact_marginals():
    """The kinetic-model DSMC of ``jaxcouette distributions`` (B2: U_w = 20, L = 8; 2·10⁴ particles per
    species, 50 cells, 10⁴ steps, key 0) and one more state (A2: U_w = 12, L = 10) in one ensemble:
    χ²/dof <= 1.3 for the gas and the tracers μ = 2 and 0.5, c_x and c_y, over |c| <= 4 against
    jc.velocity_marginal at each member's measured a (the issue's goal)."""
    m, _ = D.run_histograms(wall_speed=[D.STATE[0], 12.0], length=[D.STATE[1], 10.0], particles=20_000,
                            steps=10_000, key=0, cells=50, progress=False)
    out = {}
    for i, state in enumerate(("B2", "A2")):
        mi = m.member(i)
        for sp in ("gas", "impurity0", "impurity1"):
            for k in "xy":
                out[(state, sp, k)] = D.compare_histogram(mi, sp, k).chi2_dof
    print("chi2/dof:", {f"{s}.{sp}.c_{k}": round(v, 2) for (s, sp, k), v in out.items()},
          "a =", np.asarray(m.a).round(4))
    assert max(out.values()) <= 1.3, out


@pytest.mark.slow
def test_distributions_command(tmp_path):
    """The whole command at small size: every figure, the CSV of every bin and the JSON with the
    settings and the numbers."""
    code = cli.main(["distributions", "--out", str(tmp_path), "--particles", "2000", "--steps", "1200",
                     "--hs-particles", "2000", "--neg-particles", "2000", "--neg-steps", "1200"])
    assert code == 0
    names = {p.name for p in tmp_path.iterdir()}
    assert {"distributions_marginals.png", "distributions_joint.png", "distributions_hard_spheres.png",
            "distributions_negative_gamma.png", "distributions.csv", "distributions.json"} <= names
    meta = json.loads((tmp_path / "distributions.json").read_text())
    assert meta["settings"]["particles"] == 2000 and "versions" in meta
    res = meta["results"]
    assert {"kinetic_model", "hard_spheres", "negative_gamma_L10", "negative_gamma_L20", "negative_gamma_L30"} <= set(res)
    assert res["negative_gamma_L30"]["gamma"] < 0 < res["kinetic_model"]["gamma"]
    assert set(res["hard_spheres"]["numbers"]) == {f"{s}.c_{k}" for s in ("gas", "impurity0", "impurity1")
                                                  for k in "xy"}
