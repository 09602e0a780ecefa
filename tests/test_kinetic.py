"""The deterministic kinetic solver of the Couette channel (jaxcouette.kinetic, issue 26): default
tier on a tiny grid — one compiled program shared by every test of this file (gas + two tracer
species: μ = 2 and a tracer identical to the gas). Convergence, derivatives and the comparisons
with the theory and the DSMC at real grids are in tests/test_kinetic_slow.py (slow tier)."""
import json

import numpy as np
import pytest

import jaxcouette as jc
from jaxcouette import kinetic
from jaxcouette.couette_classes import COUETTE_CLASSES, classify_couette
from jaxcouette.dsmc.measure import GAS_FIELDS, IMPURITY_FIELDS
from jaxcouette.kinetic.checks import balances

TINY = kinetic.Discretisation(cells=24, vx=32, vy=12, tol=1e-12, fast_compile=True)


@pytest.fixture(scope="module")
def b2():
    """Run B2's channel (length 8, U_w = 20, α = 0.5 "gk") with tracers μ = 2 and μ = 1 (identical
    to the gas: ω = 1, α12 = α)."""
    return kinetic.solve_couette(alpha=0.5, wall_speed=20.0, length=8.0, mass_ratio=[2.0, 1.0],
                                 discretisation=TINY, error_estimate=False)


def test_fields_have_the_measurement_names_and_shapes(b2):
    for k in GAS_FIELDS:
        assert np.shape(getattr(b2, k)) == () and np.shape(getattr(b2, k + "_err")) == ()
    for k in IMPURITY_FIELDS:
        assert np.shape(getattr(b2, k)) == (2,)
    assert np.all(np.isnan(b2.gamma_err))  # no grid study was asked for
    assert bool(np.all(np.isfinite([getattr(b2, k) for k in GAS_FIELDS])))
    assert b2.system == jc.system.System.of(alpha=0.5, mass_ratio=[2.0, 1.0])
    prof = b2.profile()
    assert set(kinetic.PROFILE_COLUMNS) <= set(prof)
    assert prof["T"].shape == (TINY.cells,) and prof["T1"].shape == (2, TINY.cells)
    # the state is B2's γ > 0 branch: T maximal at the centre, u_x odd about the centre
    assert b2.gamma > 0 and np.argmax(prof["T"]) in (TINY.cells // 2 - 1, TINY.cells // 2)
    np.testing.assert_allclose(prof["ux"], -prof["ux"][::-1], atol=1e-9)
    assert int(b2.info["iterations"][0]) < TINY.max_iter and b2.info["residual"][0] <= TINY.tol


def test_mass_is_conserved_exactly(b2):
    for tracer in (None, 0, 1):
        b = balances(b2, tracer=tracer)
        assert abs(b["mean_density"] - 1.0) < 1e-12
        assert b["mass_flux_max"] < 1e-11  # every face, walls included: zero net flux (tol 1e-12)


def test_energy_balance(b2):
    b = balances(b2)
    # the discrete balance (walls in = drag out; the relaxation conserves energy) is exact up to the
    # velocity-grid edges; the hydrodynamic one (viscous heating = cooling + wall heat flux, from the
    # profiles) to the discretisation error of this tiny grid (γ is ~10 % off here)
    assert abs(b["energy_defect"]) < 1e-3
    assert abs(b["heating_defect"]) < 1e-2
    assert b["cooling"] > 0 and b["wall_heat_flux"] > 0  # B2: the walls carry heat away
    t = balances(b2, tracer=0)  # the tracer exchanges energy with the gas through its relaxation
    assert abs(t["energy_defect"]) < 1e-4 and t["energy_exchanged"] < 0


def test_tracer_identical_to_the_gas_is_the_gas(b2):
    assert abs(b2.chi[1] - 1.0) < 1e-12
    for k1, k in (("eta1", "eta"), ("N1", "N"), ("M1", "M"), ("Pyy1", "Pyy"), ("kappa1", "kappa"), ("phi1", "phi")):
        assert abs(getattr(b2, k1)[1] - getattr(b2, k)) < 1e-12 * max(1.0, abs(getattr(b2, k)))
    prof = b2.profile()
    np.testing.assert_allclose(prof["T1"][1], prof["T"], rtol=1e-12)
    np.testing.assert_allclose(prof["n1"][1], prof["n"], rtol=1e-12)


def test_elastic_limit():
    # the same compiled program (α is data): an elastic gas heats (γ > 0) and the walls take out
    # all the viscous heating (no drag); the identical tracer is still the gas
    r = kinetic.solve_couette(alpha=1.0, wall_speed=4.0, length=8.0, mass_ratio=[2.0, 1.0],
                              discretisation=TINY, error_estimate=False)
    b = balances(r)
    assert abs(b["energy_in"]) < 1e-9 * b["viscous_heating"] and b["energy_dissipated"] == 0.0
    assert abs(b["heating_defect"]) < 1e-2 and r.gamma > 0
    assert abs(r.chi[1] - 1.0) < 1e-12 and r.chi[0] > 1.0


def test_shear_rate_is_the_dsmc_one(b2):
    # the DSMC's B2 measures a ≈ 1.06 (docs/theory.md §9.5); the tiny grid resolves a to ~2 % (the
    # comparison with the theory at real grids: tests/test_kinetic_slow.py)
    assert abs(b2.a - 1.06) < 0.04


def test_distribution_and_marginals(b2):
    prof = b2.profile()
    c = TINY.cells // 2
    d = b2.distribution(prof["y"][c])
    n = d["wy"] @ d["g"] @ d["wx"]
    assert abs(n - prof["n"][c]) < 1e-12 * n and abs(d["T"] - prof["T"][c]) < 1e-10 * d["T"]
    d0 = b2.distribution(0.0)
    th = np.sqrt(d0["T"])
    for comp, w in (("x", d0["wx"]), ("y", d0["wy"])):
        cc, phi = b2.marginal(0.0, component=comp)
        assert abs(np.sum(w / th * phi) - 1) < 1e-12  # the grid's quadrature in c
    d1 = b2.distribution(0.0, tracer=2.0)
    assert d1["mass"] == 2.0
    with pytest.raises(ValueError, match="component"):
        b2.marginal(0.0, component="z")
    with pytest.raises(ValueError, match="y must lie"):
        b2.distribution(5.0)


def test_save_writes_csv_and_json_with_metadata(b2, tmp_path):
    paths = b2.save(tmp_path / "b2", distributions=(0.0,))
    names = {p.name for p in paths}
    assert {"b2.json", "b2_bulk.csv", "b2_profiles.csv", "b2_distribution_y0.csv"} <= names
    d = json.loads((tmp_path / "b2.json").read_text())
    assert d["metadata"]["settings"]["solver"] == "jaxcouette.kinetic"
    assert d["discretisation"]["cells"] == TINY.cells and d["system"]["tracers"][0]["mass_ratio"] == 2.0
    rows = (tmp_path / "b2_bulk.csv").read_text().splitlines()
    assert len(rows) == 2 and "gamma" in rows[0] and "chi_1" in rows[0]


def test_cli_prints_the_table_and_saves(b2, tmp_path, capsys):
    from jaxcouette import cli

    rc = cli.main(["kinetic", "--alpha", "0.5", "--wall-speed", "20", "--length", "8", "--mass-ratio", "2,1",
                   "--cells", "24", "--vx", "32", "--vy", "12", "--tol", "1e-12", "--fast-compile",
                   "--no-error-estimate", "--no-theory", "--out", str(tmp_path / "k")])  # the fixture's program
    assert rc == 0
    out = capsys.readouterr().out
    assert "gamma" in out and "disc. err" in out and "chi[1]" in out
    d = json.loads((tmp_path / "k.json").read_text())
    assert abs(d["fields"]["gamma"][0] - b2.gamma) < 1e-12
    assert (tmp_path / "k_distribution_y0.csv").exists()
    assert cli.main(["kinetic", "--alpha", "0.5", "--wall-speed", "20", "--vy", "13"]) == 2


def test_system_beside_keywords(b2):
    """``system=`` through the one rule (jaxcouette.system.resolve), as dsmc.run_couette: the same
    physics as the keywords; a keyword contradicting the system raises naming both values."""
    from jaxcouette.kinetic.solve import physics_of

    system = jc.System.of(alpha=0.5, mass_ratio=[2.0, 1.0])
    s1, p1, _ = physics_of(system=system, wall_speed=20.0, length=8.0)
    s2, p2, _ = physics_of(alpha=0.5, mass_ratio=[2.0, 1.0], wall_speed=20.0, length=8.0)
    assert s1 == s2 == b2.system
    for f in ("alpha", "mass_ratio", "size_ratio", "alpha12", "rho", "u_walls", "T_walls", "length"):
        np.testing.assert_array_equal(getattr(p1, f), getattr(p2, f))
    s3, p3, _ = physics_of(system=system, alpha=0.5, model="gk", wall_speed=20.0)  # equal keywords: allowed
    assert s3 == s1 and np.array_equal(p3.alpha12, p1.alpha12)  # (the solve is a function of these alone)
    for kw, text in ((dict(alpha=0.6), r"alpha = 0\.6 contradicts the system's alpha = 0\.5"),
                     (dict(mass_ratio=3.0), "mass_ratio"), (dict(model="viscosity"), "model")):
        with pytest.raises(ValueError, match=text):
            kinetic.solve_couette(system=system, wall_speed=20.0, discretisation=TINY, **kw)
    with pytest.raises(ValueError, match="no tracer species|alpha"):
        kinetic.solve_couette(system=jc.System.of(z=0.2), wall_speed=20.0, discretisation=TINY)


def test_cli_system_flag(tmp_path, capsys):
    from jaxcouette import cli

    path = tmp_path / "s.json"
    path.write_text(json.dumps(jc.System.of(alpha=0.5, mass_ratio=2.0).to_dict()))
    assert cli.main(["kinetic", "--system", str(path), "--alpha", "0.7", "--wall-speed", "20"]) == 2
    assert "contradicts" in capsys.readouterr().err
    assert cli.main(["kinetic", "--wall-speed", "20"]) == 2
    assert "--alpha (or --system)" in capsys.readouterr().err


@pytest.mark.parametrize("kw, text", [
    (dict(alpha=1.5), "alpha must lie in"),
    (dict(wall_temperature_lower=-1.0), "wall_temperature_lower"),
    (dict(wall_speed=None), "wall_speed is required"),
    (dict(wall_velocity_lower=-5.0, wall_velocity_upper=5.0, wall_speed=20.0), "wall_speed = 20.0 must equal"),
    (dict(length=-8.0), "length"),
    (dict(mass_ratio=-2.0), "mass_ratio"),
])
def test_bad_input_names_the_parameter(kw, text):
    args = dict(alpha=0.5, wall_speed=20.0, length=8.0, discretisation=TINY)
    args.update(kw)
    with pytest.raises(ValueError, match=text):
        kinetic.solve_couette(**args)


def test_discretisation_validates():
    with pytest.raises(ValueError, match="vy must be an even"):
        kinetic.Discretisation(vy=31)
    with pytest.raises(ValueError, match="cells"):
        kinetic.Discretisation(cells=2)
    c = kinetic.Discretisation(cells=90, vx=48, vy=48, refine=1.5).coarser()
    assert (c.cells, c.vx, c.vy) == (60, 32, 32)
    with pytest.raises(ValueError, match="members_per_call"):
        kinetic.Discretisation(members_per_call=0)


def test_wall_keywords():
    u_lo, u_hi, T_lo, T_hi = kinetic.walls_from_keywords(wall_speed=20.0)
    assert (u_lo, u_hi, T_lo, T_hi) == (-10.0, 10.0, 1.0, 1.0)
    u_lo, u_hi, *_ = kinetic.walls_from_keywords(wall_velocity_lower=0.0, wall_velocity_upper=4.0)
    assert (u_lo, u_hi) == (0.0, 4.0)
    u_lo, u_hi, T_lo, T_hi = kinetic.walls_from_keywords(wall_speed=[2.0, 4.0], wall_temperature=2.0,
                                                          wall_temperature_upper=[1.0, 3.0])
    np.testing.assert_array_equal(u_hi, [1.0, 2.0])
    np.testing.assert_array_equal(T_hi, [1.0, 3.0])
    assert T_lo == 2.0


@pytest.mark.parametrize("gamma, slope, walls, code", [
    (0.05, 0.0, (-3.0, 3.0), 0),     # heating, symmetric: maximum inside
    (0.05, 0.5, (-3.0, 3.0), 1),     # maximum at s* = 5 > 3: outside
    (-0.02, 0.01, (-3.0, 3.0), 2),   # cooling: minimum at s* = -0.25, inside
    (-0.02, 0.2, (-3.0, 3.0), 3),    # minimum at s* = -5: outside
    (0.0, 0.0, (-3.0, 3.0), 4),      # uniform temperature (USF)
    (0.0, 0.3, (-3.0, 3.0), 5),      # linear temperature, uniform heat flux (LTu)
])
def test_couette_classes(gamma, slope, walls, code):
    c = classify_couette(gamma, slope=slope, s_lower=walls[0], s_upper=walls[1])
    assert int(c) == code
    assert COUETTE_CLASSES[code]
    vec = classify_couette(np.array([gamma, gamma]), slope=slope, s_lower=walls[0], s_upper=walls[1])
    np.testing.assert_array_equal(np.asarray(vec), [code, code])


def test_couette_class_input():
    with pytest.raises(ValueError, match="s_upper"):
        classify_couette(0.1, slope=0.0, s_lower=1.0, s_upper=-1.0)
