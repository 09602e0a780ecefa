"""Tests of the ``jaxcouette`` command-line interface (jaxcouette.cli) and of jaxcouette.figures."""
import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from jaxcouette import cli, figures


def _err_line(capsys):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("jaxcouette: error: ")
    return lines[0]


@pytest.mark.parametrize("argv", [
    [],
    ["bogus"],
    ["sweep"],
    ["sweep", "gas", "--points", "x"],
    ["sweep", "gas", "--alpha", "1.5"],               # ValueError from the library
    ["sweep", "gas", "--alpha", "0.3,0.5", "--model", "nope"],
    ["sweep", "impurity", "--alpha", "0.5"],          # missing --mass-ratio
    ["sweep", "impurity", "--alpha", "0.3,0.5", "--mass-ratio", "1,2"],  # two lists
    ["sweep", "gas", "--a-min", "1.0", "--a-max", "0.9"],
    ["figures"],                                      # missing --out
    ["fit", "does-not-exist.csv"],
    ["simulate", "--alpha", "0.5"],                   # missing --wall-speed
    ["simulate", "--alpha", "0.5", "--wall-velocity-upper", "2"],   # one wall velocity, no --wall-speed
    ["simulate", "--alpha", "0.5", "--wall-speed", "3", "--wall-velocity-lower", "0", "--wall-velocity-upper", "2"],
    ["simulate", "--alpha", "0.5", "--wall-speed", "3", "--wall-temperature-lower", "0"],
    ["simulate", "--alpha", "0.5", "--wall-speed", "3", "--checkpoint-every", "500"],  # unit missing
    ["simulate", "--alpha", "0.5", "--wall-speed", "3", "--checkpoint-every-steps", "0"],
])
def test_argument_errors_one_line_exit_2(argv, capsys):
    assert cli.main(argv) == 2
    _err_line(capsys)


def test_library_error_message_is_passed_through(capsys):
    assert cli.main(["sweep", "gas", "--alpha", "1.5"]) == 2
    assert "alpha" in _err_line(capsys)


@pytest.mark.parametrize("argv, words", [
    (["--wall-speed", "3", "--wall-velocity-lower", "0", "--wall-velocity-upper", "2"],
     ("wall_speed = 3.0", "2.0 - 0.0 = 2.0")),
    (["--wall-speed", "3", "--wall-temperature-upper", "-1"], ("wall_temperature_upper",)),
    (["--wall-speed", "3", "--checkpoint-every", "500"],
     ("SECONDS", "--checkpoint-every-seconds 500", "--checkpoint-every-steps 500")),
])
def test_simulate_wall_and_checkpoint_errors_name_the_options(argv, words, capsys):
    assert cli.main(["simulate", "--alpha", "0.5"] + argv) == 2
    line = _err_line(capsys)
    assert all(w in line for w in words), line


@pytest.mark.slow  # a small DSMC run in-process
def test_simulate_per_wall_options_end_to_end(tmp_path, capsys):
    """`jaxcouette simulate` with per-wall velocities and temperatures and a restart interval in
    steps: the JSON carries the walls (settings and the result rows)."""
    out = tmp_path / "run.json"
    rc = cli.main(["simulate", "--alpha", "1", "--wall-velocity-lower", "0", "--wall-velocity-upper", "2",
                   "--wall-temperature-lower", "1", "--wall-temperature-upper", "1.5", "--particles", "400",
                   "--steps", "200", "--checkpoint", str(tmp_path / "c.npz"), "--checkpoint-every-steps", "50",
                   "--out", str(out)])
    assert rc == 0
    assert "walls at u_x = 0, 2, T_lower = 1, T_upper = 1.5" in capsys.readouterr().out
    meta = json.loads(out.read_text())
    assert meta["settings"]["wall_velocity_upper"] == 2.0 and meta["settings"]["wall_temperature_upper"] == 1.5
    row = meta["results"]
    assert (row["wall_speed"], row["wall_temperature"], row["wall_temperature_lower"]) == (2.0, 1.25, 1.0)
    assert not (tmp_path / "c.npz").exists()


def test_console_script_exit_status():
    r = subprocess.run([sys.executable, "-c", "import sys; from jaxcouette.cli import main; "
                        "sys.exit(main(['sweep', 'gas', '--alpha', '-1']))"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and r.stderr.startswith("jaxcouette: error:")
    assert "Traceback" not in r.stderr


def test_sweep_gas_writes_csv_and_json(tmp_path, capsys):
    out = tmp_path / "sweep.csv"
    rc = cli.main(["sweep", "gas", "--alpha", "0.5", "--a-min", "0.62", "--a-max", "2",
                   "--points", "5", "--out", str(out)])
    assert rc == 0
    assert "[sweep 1/1]" in capsys.readouterr().out
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 5
    for c in ("alpha", "a", "a2", "gamma", "eta", "N", "M", "kappa", "phi", "converged"):
        assert c in rows[0]
    a = np.array([float(r["a"]) for r in rows])
    g = np.array([float(r["gamma"]) for r in rows])
    assert a[0] == pytest.approx(0.62) and a[-1] == pytest.approx(2.0)
    assert g[0] < 0 < g[-1]  # both branches (a_th = 0.7655)
    assert all(float(r["converged"]) == 1 for r in rows)
    meta = json.loads(out.with_suffix(".json").read_text())
    st = meta["settings"]
    assert st["system"] == "gas" and st["points"] == 5
    assert st["parameters"][0]["a_th"] == pytest.approx(0.7654655, abs=1e-6)
    for k in ("jaxcouette", "jax", "python"):
        assert k in meta["versions"]
    assert meta["columns"][:3] == ["alpha", "a", "a2"]


@pytest.mark.slow
def test_fit_subcommand_recovers_alpha(tmp_path, capsys):
    """`jaxcouette fit` on noiseless theory data (α = 0.5) writes estimates close to 0.5."""
    import json

    import jaxcouette as jc

    a = np.array([0.9, 1.1, 1.4, 1.8])
    g = np.asarray(jc.solve_gas(a, alpha=0.5).gamma)
    p = tmp_path / "d.csv"
    p.write_text("a,gamma,gamma_err\n" + "".join(f"{float(x)!r},{float(y)!r},0.002\n" for x, y in zip(a, g)))
    out = tmp_path / "est.json"
    rc = cli.main(["fit", str(p), "--out", str(out)])
    assert rc == 0
    est = json.loads(out.read_text())
    assert est["params"] == ["alpha"] and abs(est["result"]["params"]["alpha"] - 0.5) < 1e-6, est


def _fake_theory():
    a = np.linspace(0.61, 1.5, 40)
    ath, ac = 0.7654655, 0.6097487
    th = {"a": a, "a2": a**2, "gamma": 0.1 * (a - ath), "branch": np.where(a >= ath, 1.0, -1.0)}
    for mu in figures.MASS_RATIOS:
        th[f"chi_mu{mu:g}"] = mu**0.5 + 0.1 * a
        th[f"eta1_mu{mu:g}"] = 1 - 0.3 * a
        th[f"N1_mu{mu:g}"] = 0.5 * a
        th[f"M1_mu{mu:g}"] = 0.05 * (a - ath)
    th.update(a_th=ath, a_c=ac, gamma_c=-0.03, z=0.25)
    return th


def test_plot_and_csv_writers(tmp_path):
    pytest.importorskip("matplotlib")
    th = _fake_theory()
    pts, _ = figures.load_cached_points()
    assert {p["mu"] for p in pts} == set(figures.MASS_RATIOS)
    for p in pts:
        for k in figures.DSMC_KEYS:
            assert np.isfinite(p[k]) and p[k + "_err"] >= 0
    figures.write_theory_csv(th, tmp_path / "theory.csv")
    figures.write_points_csv(pts, tmp_path / "dsmc.csv")
    paths = figures.plot_figures(th, pts, tmp_path)
    names = {p.name for p in paths}
    assert names == {f"{s}.png" for s in figures.FIGURES.values()} | {"figures.png"}
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = (tmp_path / "theory.csv").read_text().splitlines()[0].split(",")
    assert {"a", "a2", "gamma", "branch", "chi_mu2", "chi_mu0.5", "eta1_mu2", "N1_mu2", "M1_mu2"} <= set(header)
    with (tmp_path / "dsmc.csv").open() as f:
        assert len(list(csv.DictReader(f))) == len(pts)


@pytest.mark.slow
def test_figures_no_dsmc_end_to_end(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    rc = cli.main(["figures", "--no-dsmc", "--points", "60", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "[figures]" in out
    for name in ["theory.csv", "dsmc.csv", "figures.json", "figures.png"] + \
            [f"{s}.png" for s in figures.FIGURES.values()]:
        assert (tmp_path / name).stat().st_size > 0, name
    meta = json.loads((tmp_path / "figures.json").read_text())
    assert meta["results"]["a_th"] == pytest.approx(0.7654655, abs=1e-6)
    assert meta["versions"]["jaxcouette"] and meta["settings"]["model"] == "gk"
    th = np.genfromtxt(tmp_path / "theory.csv", delimiter=",", names=True)
    assert np.all(th["converged"] == 1)


def test_figures_leave_the_matplotlib_backend_alone(tmp_path):
    """Plotting uses the object API (Figure + Agg canvas): the user's backend is not switched and
    pyplot is never imported (a fresh process, so no other test can have imported it)."""
    pytest.importorskip("matplotlib")
    code = (
        "import sys, json, matplotlib; matplotlib.use('svg')\n"
        "from jaxcouette import figures\n"
        "pts, _ = figures.load_cached_points()\n"
        "th = json.loads(sys.argv[2]); th = {k: __import__('numpy').asarray(v) if isinstance(v, list) else v "
        "for k, v in th.items()}\n"
        "figures.plot_figures(th, pts, sys.argv[1])\n"
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    th = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in _fake_theory().items()}
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path), json.dumps(th)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "figures.png").stat().st_size > 0
