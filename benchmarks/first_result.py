"""Time to the first answer in a fresh process, side by side with a bare ``import jaxcouette``.

Every row is a fresh ``python -c`` subprocess timed from outside (interpreter start to exit), in
rounds that interleave the rows; each round's bare import (``import jax; import jaxcouette; from
jaxcouette import fit``) is the reference of that round's ratios. Rows (issue 23's table):

* ``first γ + χ``: ``solve_gas(1.2, alpha=0.5)`` then ``solve_impurity(1.2, alpha=0.5, mass_ratio=2)``;
* ``fit 12 γ + χ``: ``fit_restitution`` of 12 synthetic points (α = α12 = 0.5, μ = 2, 1 % noise in
  a, 0.5 % in γ, 0.3 % in χ), ``params=("alpha", "alpha12")``, without and with the default profile
  intervals; "then viscosity": the same data with ``model="viscosity"`` in the same process (the
  time of that second fit alone, divided by the round's bare import);
* ``DSMC → fit``: two DSMC runs (kinetic model, ``model="viscosity"``, α = 0.6, μ = 2, U_w = 14
  and 20, 4000 particles, 3000 steps; simulated once in the set-up and saved as JSON rows) read by
  ``FitData.from_measurements`` and fitted (γ + χ, α), then the other preset in the same process;
* ``CLI fit``: ``jaxcouette fit data.csv --params alpha`` on 10 γ points (+ its residual plot);
* ``SciPy script, first γ + χ``: the quad + brentq reference (tests/references), for scale.

"warm" means the caches (JAX's compilation cache and jaxcouette's program store, one private
directory per row) were filled by one earlier process doing the same; "empty" a new empty
directory every round. Inside each process JAX's monitoring events split the time into tracing,
lowering, XLA compilation and cache retrieval (the ``trace``/``lower``/``compile``/``load``
columns, seconds, medians). ``--before PATH`` (a checkout of an earlier version, e.g. main before a
change) adds every jaxcouette row for that version, in the same rounds. ``--batch`` also times
``fit_restitution_batch`` of 256 data sets against single fits of the same data sets (steady
state, one process).

Usage: python benchmarks/first_result.py [--rounds 3] [--before /path/to/old] [--batch] [--out out/bench]
Writes first_result.csv/.json (+ first_result.png) to --out.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import common

ROOT = pathlib.Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "references" / "reference.py"
if not REFERENCE.exists():  # older layout
    REFERENCE = ROOT / "jaxcouette" / "reference.py"

BARE = "import jax; import jaxcouette; from jaxcouette import fit"

_PRELUDE = """
import time, json, collections, sys
t0 = time.perf_counter()
import jax
jax.config.update("jax_enable_x64", True)
from jax import monitoring
acc = collections.defaultdict(float)
monitoring.register_event_duration_secs_listener(lambda name, d, **kw: acc.__setitem__(name, acc[name] + d))
def split():
    key = lambda s: sum(v for k, v in acc.items() if k.endswith(s))
    return dict(trace_s=key("jaxpr_trace_duration"), lower_s=key("jaxpr_to_mlir_module_duration"),
                compile_s=key("backend_compile_duration"), load_s=key("cache_retrieval_time_sec"))
import numpy as np
import jaxcouette as jc
from jaxcouette import fit
t1 = time.perf_counter()
"""

FIRST = _PRELUDE + """
g = float(jc.solve_gas(1.2, alpha=0.5).gamma)
c = float(jc.solve_impurity(1.2, alpha=0.5, mass_ratio=2.0).chi)
print(json.dumps(dict(import_s=t1 - t0, work_s=time.perf_counter() - t1, value=[g, c], **split())))
"""

FIT = _PRELUDE + """
d = json.loads(open(sys.argv[1]).read())
data = fit.FitData(**{k: np.asarray(v) if isinstance(v, list) else v for k, v in d.items()})
intervals = sys.argv[2] == "1"
r = fit.fit_restitution(data, params=("alpha", "alpha12"), intervals=intervals)
t2 = time.perf_counter()
s1 = split()
r2 = fit.fit_restitution(data, params=("alpha", "alpha12"), intervals=intervals, model="viscosity")
t3 = time.perf_counter()
s2 = {k: v - s1[k] for k, v in split().items()}
print(json.dumps(dict(import_s=t1 - t0, work_s=t2 - t1, value=[r.params["alpha"], r2.params["alpha"]], **s1,
                      second_s=t3 - t2, second_split=s2)))
"""

DSMC_FIT = _PRELUDE + """
rows = json.loads(open(sys.argv[1]).read())
data = fit.FitData.from_measurements(rows)
r = fit.fit_restitution(data, params=("alpha",), model="viscosity")
t2 = time.perf_counter()
s1 = split()
r2 = fit.fit_restitution(data, params=("alpha",), model="gk")
t3 = time.perf_counter()
s2 = {k: v - s1[k] for k, v in split().items()}
print(json.dumps(dict(import_s=t1 - t0, work_s=t2 - t1, value=[r.params["alpha"], r2.params["alpha"]], **s1,
                      second_s=t3 - t2, second_split=s2)))
"""

SCIPY = """
import importlib.util, sys, math
spec = importlib.util.spec_from_file_location("ref", sys.argv[1])
ref = importlib.util.module_from_spec(spec); spec.loader.exec_module(ref)
z = 0.25
g = ref.gamma_sp(1.2, z)
c = ref.chi_sp(1.2, z, alpha=0.5, alpha12=0.5, mass_ratio=2.0, gamma=g)
print(g, c)
"""


def run(argv, env):
    # an older checkout runs from its own directory: `python -c` puts the working directory first on
    # sys.path, ahead of PYTHONPATH, so from ROOT it would import this tree's package
    t0 = time.perf_counter()
    p = subprocess.run(argv, env=env, capture_output=True, text=True, cwd=env.get("PYTHONPATH") or ROOT)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(" ".join(map(str, argv[:3])) + "\n" + p.stderr[-3000:])
    return dt, p.stdout


def make_inputs(tmp):
    """The synthetic fit data, the CLI's CSV and the two DSMC runs (JSON rows), once."""
    import numpy as np

    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxcouette as jc
    from jaxcouette import dsmc

    rng = np.random.default_rng(0)
    a = np.linspace(0.9, 1.8, 12)
    s = jc.solve_impurity(a, alpha=0.5, mass_ratio=2.0)
    g, c = np.asarray(s.gas.gamma), np.asarray(s.chi)
    fit_data = dict(a=(a * (1 + 0.01 * rng.standard_normal(12))).tolist(), a_err=(0.01 * a).tolist(),
                    gamma=(g * (1 + 0.005 * rng.standard_normal(12))).tolist(), gamma_err=(0.005 * g).tolist(),
                    chi=(c * (1 + 0.003 * rng.standard_normal(12))).tolist(), chi_err=(0.003 * c).tolist(),
                    mass_ratio=2.0)
    (tmp / "fit.json").write_text(json.dumps(fit_data))
    a10 = np.linspace(0.9, 2.0, 10)
    g10 = np.asarray(jc.solve_gas(a10, alpha=0.5).gamma)
    lines = ["a,a_err,gamma,gamma_err"] + [
        f"{x * (1 + 0.01 * rng.standard_normal()):.10g},{0.01 * x:.6g},{y * (1 + 0.005 * rng.standard_normal()):.10g},"
        f"{0.005 * y:.6g}" for x, y in zip(a10, g10)]
    (tmp / "data.csv").write_text("\n".join(lines) + "\n")
    m = dsmc.run_couette(alpha=0.6, model="viscosity", wall_speed=[14.0, 20.0], length=8.0, particles=4000,
                         steps=3000, mass_ratio=2.0, key=1)
    keep = ("a", "a_err", "gamma", "gamma_err", "chi", "chi_err", "cov_a_gamma", "cov_a_chi", "cov_gamma_chi")
    rows = [{k: float(np.asarray(getattr(m, k))[i]) for k in keep} | {"mass_ratio": 2.0} for i in range(2)]
    (tmp / "dsmc.json").write_text(json.dumps(rows))
    return tmp / "fit.json", tmp / "data.csv", tmp / "dsmc.json"


def variants(inputs, before):
    fit_json, csv, dsmc_json = inputs
    cli = [sys.executable, "-m", "jaxcouette.cli", "fit", str(csv), "--params", "alpha", "--out", "{tmp}/est.json"]
    base = {
        "first γ + χ, warm": ([sys.executable, "-c", FIRST], "warm"),
        "first γ + χ, empty cache": ([sys.executable, "-c", FIRST], "empty"),
        "fit 12 γ + χ, no intervals, warm": ([sys.executable, "-c", FIT, str(fit_json), "0"], "warm"),
        "fit 12 γ + χ, intervals, warm": ([sys.executable, "-c", FIT, str(fit_json), "1"], "warm"),
        "fit 12 γ + χ, intervals, empty cache": ([sys.executable, "-c", FIT, str(fit_json), "1"], "empty"),
        "DSMC → fit (2 runs, γ + χ), warm": ([sys.executable, "-c", DSMC_FIT, str(dsmc_json)], "warm"),
        "CLI jaxcouette fit (10 γ), warm": (cli, "warm"),
    }
    out = {"bare import": ([sys.executable, "-c", BARE], None)}
    for name, (argv, cache) in base.items():
        out[name] = (argv, cache, str(ROOT))
        if before:
            out["before: " + name] = (argv, cache, before)
    out["SciPy script, first γ + χ"] = ([sys.executable, "-c", SCIPY, str(REFERENCE)], None, None)
    return out


def batch_timing(fit_json):
    """(seconds per data set of single fits, of one batch of 256) over the same 256 data sets."""
    import numpy as np

    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxcouette import fit

    d = json.loads(pathlib.Path(fit_json).read_text())
    rng = np.random.default_rng(1)
    base = {k: np.asarray(v) for k, v in d.items() if isinstance(v, list)}
    a, g, c = base["a"], base["gamma"], base["chi"]
    sets = [fit.FitData(a=a * (1 + 0.01 * rng.standard_normal(a.size)), a_err=base["a_err"],
                        gamma=g * (1 + 0.005 * rng.standard_normal(a.size)), gamma_err=base["gamma_err"],
                        chi=c * (1 + 0.003 * rng.standard_normal(a.size)), chi_err=base["chi_err"], mass_ratio=2.0)
            for _ in range(256)]
    kw = dict(params=("alpha", "alpha12"), intervals=False)
    fit.fit_restitution(sets[0], **kw)
    fit.fit_restitution_batch(sets, **kw)
    t0 = time.perf_counter()
    singles = [fit.fit_restitution(s, **kw) for s in sets[:32]]
    single = (time.perf_counter() - t0) / 32
    t0 = time.perf_counter()
    rb = fit.fit_restitution_batch(sets, **kw)
    per = (time.perf_counter() - t0) / 256
    same = max(abs(r.params["alpha"] - rb.params["alpha"][i]) for i, r in enumerate(singles))
    return dict(single_s=single, batch_per_set_s=per, ratio=per / single, evaluations_mean=float(np.mean(rb.iterations)),
                evaluations_max=int(np.max(rb.iterations)), max_alpha_difference=same)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--before", default=None, help="path of an older checkout to time beside this one")
    ap.add_argument("--batch", action="store_true", help="also time fit_restitution_batch of 256 data sets")
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base_env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAXCOUETTE_CACHE"))}
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="jc-first-"))
    print("# machine:", common.machine_line(), "(shared machine: other jobs may run concurrently)")
    print(f"# load average at start: {os.getloadavg()}", flush=True)
    inputs = make_inputs(tmp)
    rows_def = variants(inputs, args.before)

    def env_for(name, cache, path, r):
        env = dict(base_env)
        if path is not None:
            env["PYTHONPATH"] = path
        if cache == "warm":
            env["JAXCOUETTE_CACHE_DIR"] = str(tmp / ("warm-" + str(abs(hash(name)))))
        elif cache == "empty":
            d = tmp / f"empty-{abs(hash(name))}-{r}"
            shutil.rmtree(d, ignore_errors=True)
            env["JAXCOUETTE_CACHE_DIR"] = str(d)
        return env

    for name, spec in rows_def.items():  # fill the warm caches
        if len(spec) == 3 and spec[1] == "warm":
            argv_ = [a.replace("{tmp}", str(tmp)) for a in spec[0]]
            run(argv_, env_for(name, "warm", spec[2], -1))
    times = {k: [] for k in rows_def}
    ratios = {k: [] for k in rows_def}
    details = {}
    for r in range(args.rounds):
        row = {}
        for name, spec in rows_def.items():
            argv_, cache, path = (spec + (None,))[:3] if len(spec) == 2 else spec
            argv_ = [a.replace("{tmp}", str(tmp)) for a in argv_]
            dt, stdout = run(argv_, env_for(name, cache, path, r))
            row[name] = dt
            last = stdout.strip().splitlines()[-1] if stdout.strip() else ""
            if last.startswith("{"):
                details.setdefault(name, []).append(json.loads(last))
        for name, dt in row.items():
            times[name].append(dt)
            ratios[name].append(dt / row["bare import"])
            for x in details.get(name, [])[-1:]:
                if "second_s" in x:  # the second preset of the same process, alone
                    sec = name.replace("warm", "").replace("empty cache", "").rstrip(", ")
                    key = f"{sec} → then the other preset ({'warm' if 'warm' in name else 'empty cache'})"
                    times.setdefault(key, []).append(x["second_s"])
                    ratios.setdefault(key, []).append(x["second_s"] / row["bare import"])
                    details.setdefault(key, []).append(dict(x["second_split"], value=x["value"]))
        print(f"round {r + 1}: " + ", ".join(f"{k} {v:.2f} s" for k, v in row.items()), flush=True)
    table = []
    for name in times:
        t, q = times[name], ratios[name]
        brk = {}
        d = details.get(name)
        if d:
            brk = {k: statistics.median(x[k] for x in d) for k in ("trace_s", "lower_s", "compile_s", "load_s")}
            brk["value"] = d[-1].get("value")
        table.append(dict(row=name, median_s=statistics.median(t), min_s=min(t), max_s=max(t),
                          ratio_median=statistics.median(q), ratio_min=min(q), ratio_max=max(q), **brk))
    print(f"\n# load average at end: {os.getloadavg()}; {args.rounds} interleaved rounds, fresh processes")
    print("| row | wall s (median, range) | ÷ bare import (median, range) | trace s | lower s | compile s | load s |")
    print("|---|---|---|---|---|---|---|")
    for r in table:
        extra = (f"{r['trace_s']:.2f} | {r['lower_s']:.2f} | {r['compile_s']:.2f} | {r['load_s']:.2f}"
                 if "trace_s" in r else " | | | ")
        print(f"| {r['row']} | {r['median_s']:.2f} ({r['min_s']:.2f}–{r['max_s']:.2f}) | "
              f"{r['ratio_median']:.2f}× ({r['ratio_min']:.2f}–{r['ratio_max']:.2f}) | {extra} |")
    batch = None
    if args.batch:
        batch = batch_timing(inputs[0])
        print(f"\nfit_restitution_batch of 256: {batch['batch_per_set_s'] * 1e3:.1f} ms per data set against "
              f"{batch['single_s'] * 1e3:.1f} ms per single fit of the same data sets ({batch['ratio']:.2f}×); "
              f"evaluations mean {batch['evaluations_mean']:.1f}, max {batch['evaluations_max']}; "
              f"estimates agree to {batch['max_alpha_difference']:.1e}")
    common.write_rows(table, out / "first_result.csv", rounds=args.rounds, before=args.before, batch=batch,
                      loadavg=os.getloadavg())
    if not args.no_plot:
        _plot(table, out / "first_result.png", args.rounds)
    shutil.rmtree(tmp, ignore_errors=True)
    return table


def _plot(table, path, rounds):
    from jaxcouette.figures import new_figure

    fig = new_figure((9.0, 0.42 * len(table) + 1.2))
    ax = fig.add_subplot()
    names = [r["row"] for r in table]
    y = range(len(names))
    col = ["0.6" if "bare" in n else ("tab:orange" if "SciPy" in n else ("tab:red" if n.startswith("before")
                                                                        else "tab:blue")) for n in names]
    ax.barh(list(y), [r["ratio_median"] for r in table], color=col)
    ax.set_yticks(list(y))
    ax.set_yticklabels(names, fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    for i, r in enumerate(table):
        ax.text(r["ratio_median"] * 1.05, i, f"{r['median_s']:.1f} s ({r['ratio_median']:.1f}×)", va="center", fontsize=7)
    ax.set_xlim(right=8 * max(r["ratio_median"] for r in table))  # room for the labels
    ax.axvline(1.0, color="k", lw=0.8)
    ax.set_xlabel("wall time of a fresh process ÷ bare import of the same round (log)")
    ax.set_title(f"time to the first answer ({os.cpu_count()} shared CPU cores; median of {rounds})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
