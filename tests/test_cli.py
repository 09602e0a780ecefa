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


# ------------------------------------------------------------------------ --system (issue 24)
def _system_file(tmp_path, *args, name="s.json"):
    p = tmp_path / name
    assert cli.main(["system", *args, "--out", str(p)]) == 0
    return p


def test_system_subcommand_writes_the_system(tmp_path, capsys):
    from jaxcouette.system import System

    p = _system_file(tmp_path, "--alpha", "0.5", "--model", "viscosity", "--mass-ratio", "2,0.5", "--alpha12", "0.7")
    assert System.from_dict(json.loads(p.read_text())) == System.of(alpha=0.5, model="viscosity",
                                                                     mass_ratio=(2.0, 0.5), alpha12=0.7)
    assert "tracer mu = 0.5, omega = 1, alpha12 = 0.7" in capsys.readouterr().out
    one = _system_file(tmp_path, "--alpha", "0.5", "--mass-ratio", "2", name="one.json")
    assert System.from_dict(json.loads(one.read_text())).scalar_tracer
    z = _system_file(tmp_path, "--z", "0.3", name="z.json")
    assert System.from_dict(json.loads(z.read_text())) == System(z=0.3)
    assert cli.main(["system", "--alpha", "0.5", "--z", "0.3", "--out", str(tmp_path / "x.json")]) == 2
    assert "exactly one of --alpha" in _err_line(capsys)


def test_sweep_with_a_system_file_is_the_sweep_with_flags(tmp_path, capsys):
    s = _system_file(tmp_path, "--alpha", "0.5", "--model", "viscosity", "--mass-ratio", "2,0.5", "--alpha12", "0.7")
    common = ["--points", "4", "--a-max", "1.6"]
    assert cli.main(["sweep", "impurity", "--system", str(s), "--out", str(tmp_path / "a.csv")] + common) == 0
    assert cli.main(["sweep", "impurity", "--alpha", "0.5", "--model", "viscosity", "--mass-ratio", "2,0.5",
                     "--alpha12", "0.7", "--out", str(tmp_path / "b.csv")] + common) == 0
    # the same rows, bit for bit as written (one block per tracer species)
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    side = json.loads((tmp_path / "a.json").read_text())["settings"]
    assert side["physical_system"]["model"] == "viscosity" and side["scanned"] == "mass_ratio"
    assert cli.main(["sweep", "gas", "--system", str(s), "--out", str(tmp_path / "g.csv")] + common) == 0
    assert cli.main(["sweep", "gas", "--alpha", "0.5", "--model", "viscosity", "--out", str(tmp_path / "h.csv")]
                    + common) == 0
    assert (tmp_path / "g.csv").read_text() == (tmp_path / "h.csv").read_text()
    capsys.readouterr()


def test_a_flag_contradicting_the_system_file_is_one_error_line(tmp_path, capsys):
    s = _system_file(tmp_path, "--alpha", "0.5", "--mass-ratio", "2")
    gas = _system_file(tmp_path, "--alpha", "0.5", name="gas.json")
    other = _system_file(tmp_path, "--alpha", "0.6", "--mass-ratio", "2,0.5", name="other.json")
    data = tmp_path / "d.csv"
    data.write_text("a,gamma,gamma_err\n1.0,0.03,0.002\n1.2,0.06,0.002\n")
    capsys.readouterr()
    for argv, words in [
        (["sweep", "impurity", "--alpha", "0.6"], ("alpha = 0.6", "alpha = 0.5")),
        (["sweep", "impurity", "--mass-ratio", "1,2"], ("--mass-ratio takes one value with --system",)),
        (["simulate", "--wall-speed", "3", "--alpha", "0.6"], ("alpha = 0.6", "alpha = 0.5")),
        (["simulate", "--wall-speed", "3", "--model", "viscosity"], ("model = 'viscosity'", "model = 'gk'")),
        (["compare", "--out", str(tmp_path / "c"), "--alpha", "0.6"], ("alpha = 0.6", "alpha = 0.5")),
        ([ "fit", str(data), "--size-ratio", "2"], ("size_ratio = 2.0", "size_ratio = 1.0")),
    ]:
        assert cli.main(argv + ["--system", str(s)]) == 2, argv
        line = _err_line(capsys)
        assert all(w in line for w in words), (argv, line)
    assert cli.main(["figures", "--out", str(tmp_path / "f"), "--system", str(gas)]) == 2
    assert "tracer species" in _err_line(capsys)
    assert cli.main(["figures", "--no-dsmc", "--out", str(tmp_path / "f"), "--system", str(other)]) == 2
    line = _err_line(capsys)
    assert "cached DSMC data set" in line and "alpha (0.6 vs 0.5)" in line, line
    assert cli.main(["sweep", "gas", "--system", str(tmp_path / "missing.json")]) == 2
    assert "no such file" in _err_line(capsys)


@pytest.mark.slow  # two fits and two small DSMC runs
def test_fit_and_simulate_with_a_system_file_are_the_runs_with_flags(tmp_path, capsys):
    import jaxcouette as jc

    s = _system_file(tmp_path, "--alpha", "0.5", "--model", "viscosity", "--mass-ratio", "2")
    a = np.array([1.2, 1.4, 1.7])
    g = jc.solve_impurity(a, alpha=0.5, mass_ratio=2.0, model="viscosity")
    p = tmp_path / "d.csv"
    p.write_text("a,gamma,gamma_err,chi,chi_err\n" + "".join(
        f"{x!r},{y!r},0.002,{c!r},0.01\n" for x, y, c in zip(a.tolist(), np.asarray(g.gas.gamma).tolist(),
                                                             np.asarray(g.chi).tolist())))
    # the system fixes alpha12 = 0.5 (what the fit does not fit comes from the system)
    for i, argv in enumerate((["--system", str(s)], ["--model", "viscosity", "--mass-ratio", "2", "--alpha12", "0.5"])):
        assert cli.main(["fit", str(p), "--no-intervals", "--out", str(tmp_path / f"e{i}.json")] + argv) == 0
    e0, e1 = (json.loads((tmp_path / f"e{i}.json").read_text())["result"] for i in range(2))
    assert e0["params"] == e1["params"] and abs(e0["params"]["alpha"] - 0.5) < 1e-6
    run = ["simulate", "--wall-speed", "3", "--particles", "300", "--steps", "120", "--length", "4"]
    for i, argv in enumerate((["--system", str(s)], ["--alpha", "0.5", "--model", "viscosity", "--mass-ratio", "2"])):
        assert cli.main(run + argv + ["--out", str(tmp_path / f"r{i}.json")]) == 0
    r0, r1 = (json.loads((tmp_path / f"r{i}.json").read_text())["results"] for i in range(2))
    assert r0 == r1  # the same run, bit for bit
    capsys.readouterr()


@pytest.mark.slow  # the figures' theory twice, and a tiny comparison twice
def test_figures_and_compare_with_the_seed_system_are_the_defaults(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from jaxcouette.comparison import compare_hard_spheres

    seed = tmp_path / "seed.json"
    seed.write_text(json.dumps(figures.SEED.to_dict()))
    for name, extra in (("plain", []), ("system", ["--system", str(seed)])):
        assert cli.main(["figures", "--no-dsmc", "--points", "30", "--out", str(tmp_path / name)] + extra) == 0
    assert (tmp_path / "plain" / "theory.csv").read_text() == (tmp_path / "system" / "theory.csv").read_text()
    kw = dict(runs=((12.0, 10.0),), particles=1000, steps=60, figures=False, progress=False, points=20)
    r0 = compare_hard_spheres(out=tmp_path / "c0", **kw)
    r1 = compare_hard_spheres(out=tmp_path / "c1", system=figures.SEED, alpha=0.5, **kw)
    assert r0.rows == r1.rows
    capsys.readouterr()
