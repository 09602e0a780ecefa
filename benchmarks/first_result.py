"""Time to the first result in a fresh process, side by side with a bare ``import jax; import jaxcouette``.

Each measurement is a fresh ``python -c`` subprocess, timed from outside (interpreter start to exit):

* ``bare import``: ``import jax; import jaxcouette`` (the reference of the ratios);
* ``first γ + χ, warm cache``: import, x64 on, ``solve_gas(1.2, alpha=0.5)``, then
  ``solve_impurity(1.2, alpha=0.5, mass_ratio=2)`` with the compilation cache filled by an
  earlier process (jaxcouette.cache; ``JAXCOUETTE_CACHE_DIR`` pointed at a private directory);
* ``first γ + χ, empty cache``: the same with an empty cache directory;
* ``first γ + χ, no cache`` (``JAXCOUETTE_CACHE_DIR=off``) and, with ``--before PATH`` (a checkout
  of an earlier version, e.g. main before this change), that version with no cache;
* ``SciPy script, first γ + χ``: the quad + brentq reference of jaxcouette.reference loaded as a
  plain module (no jax import), γ(1.2) and χ(1.2) at α = 0.5, μ = 2.

Rounds are interleaved (bare, warm, cold, ... in turn) and repeated; the table gives the median and
the range, and the ratios to the bare import of the same round. Inside one extra process per
variant the first calls are broken down into tracing, lowering to MLIR, XLA compilation (or cache
retrieval) and the rest (running, Python), from JAX's monitoring events.

Usage: python benchmarks/first_result.py [--rounds 5] [--before /path/to/old/checkout] [--out out/bench]
Writes first_result.csv/.json and first_result.png to --out.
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

BARE = "import jax; import jaxcouette"
FIRST = """
import time, json, collections
t0 = time.perf_counter()
import jax
jax.config.update("jax_enable_x64", True)
from jax import monitoring
acc = collections.defaultdict(float)
monitoring.register_event_duration_secs_listener(lambda name, d, **kw: acc.__setitem__(name, acc[name] + d))
import jaxcouette as jc
t1 = time.perf_counter()
g = float(jc.solve_gas(1.2, alpha=0.5).gamma)
t2 = time.perf_counter()
c = float(jc.solve_impurity(1.2, alpha=0.5, mass_ratio=2.0).chi)
t3 = time.perf_counter()
key = lambda s: [v for k, v in acc.items() if k.endswith(s)]
print(json.dumps(dict(import_s=t1 - t0, gas_s=t2 - t1, impurity_s=t3 - t2, gamma=g, chi=c,
                      trace_s=sum(key("jaxpr_trace_duration")), lower_s=sum(key("jaxpr_to_mlir_module_duration")),
                      compile_s=sum(key("backend_compile_duration")),
                      retrieval_s=sum(key("cache_retrieval_time_sec")))))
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


def run(code, env, *args):
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True, cwd=ROOT)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(p.stderr[-2000:])
    return dt, p.stdout


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--before", default=None, help="path of an older checkout to time without a cache")
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base_env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAXCOUETTE_CACHE"))}
    base_env["PYTHONPATH"] = str(ROOT)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="jc-first-"))
    warm_dir = tmp / "warm"
    variants = {"bare import": (BARE, {}), "first γ + χ, warm cache": (FIRST, {"JAXCOUETTE_CACHE_DIR": str(warm_dir)}),
                "first γ + χ, empty cache": (FIRST, "cold"), "first γ + χ, no cache": (FIRST, {"JAXCOUETTE_CACHE_DIR": "off"})}
    if args.before:
        variants["before (no cache)"] = (FIRST, {"JAXCOUETTE_CACHE_DIR": "off", "PYTHONPATH": args.before})
    variants["SciPy script, first γ + χ"] = (SCIPY, {})
    print("# machine:", common.machine(), "(shared machine: other jobs may run concurrently)")
    print(f"# load average at start: {os.getloadavg()}")
    run(FIRST, dict(base_env, JAXCOUETTE_CACHE_DIR=str(warm_dir)))  # fill the warm cache
    times = {k: [] for k in variants}
    ratios = {k: [] for k in variants}
    details = {}
    for r in range(args.rounds):
        row = {}
        for name, (code, extra) in variants.items():
            env = dict(base_env)
            if extra == "cold":
                d = tmp / f"cold{r}"
                shutil.rmtree(d, ignore_errors=True)
                env["JAXCOUETTE_CACHE_DIR"] = str(d)
            else:
                env.update(extra)
            extra_args = [str(ROOT / "tests" / "references" / "reference.py")] if code is SCIPY else []
            dt, stdout = run(code, env, *extra_args)
            row[name] = dt
            if code is FIRST:
                details.setdefault(name, []).append(json.loads(stdout.strip().splitlines()[-1]))
        for name, dt in row.items():
            times[name].append(dt)
            ratios[name].append(dt / row["bare import"])
        print(f"round {r + 1}: " + ", ".join(f"{k} {v:.2f} s" for k, v in row.items()), flush=True)
    rows = []
    for name in variants:
        t, q = times[name], ratios[name]
        d = details.get(name)
        brk = {}
        if d:
            brk = {k: statistics.median(x[k] for x in d) for k in ("import_s", "gas_s", "impurity_s", "trace_s",
                                                                       "lower_s", "compile_s", "retrieval_s")}
        rows.append(dict(variant=name, median_s=statistics.median(t), min_s=min(t), max_s=max(t),
                         ratio_to_bare_median=statistics.median(q), ratio_min=min(q), ratio_max=max(q), **brk))
    print(f"\n# load average at end: {os.getloadavg()}; {args.rounds} interleaved rounds, fresh processes")
    print("| variant | wall s (median, range) | ÷ bare import (median, range) | trace s | lower s | XLA compile s | cache load s |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        extra = (f"{r['trace_s']:.2f} | {r['lower_s']:.2f} | {r['compile_s']:.2f} | {r['retrieval_s']:.2f}"
                 if "trace_s" in r else " | | | ")
        print(f"| {r['variant']} | {r['median_s']:.2f} ({r['min_s']:.2f}–{r['max_s']:.2f}) | "
              f"{r['ratio_to_bare_median']:.2f}× ({r['ratio_min']:.2f}–{r['ratio_max']:.2f}) | {extra} |")
    common.write_rows(rows, out / "first_result.csv", rounds=args.rounds, before=args.before,
                      loadavg=os.getloadavg(), what="solve_gas(1.2, alpha=0.5) then solve_impurity(1.2, alpha=0.5, mass_ratio=2)")
    shutil.rmtree(tmp, ignore_errors=True)
    if not args.no_plot:
        from jaxcouette.figures import new_figure

        fig = new_figure((7.8, 4.2))
        ax = fig.add_subplot()
        names = [r["variant"] for r in rows]
        med = [r["median_s"] for r in rows]
        err = [[r["median_s"] - r["min_s"] for r in rows], [r["max_s"] - r["median_s"] for r in rows]]
        colors = ["0.6" if "bare" in n else ("tab:orange" if "SciPy" in n else ("tab:red" if "before" in n else "tab:blue"))
                  for n in names]
        y = range(len(names))
        ax.barh(list(y), med, xerr=err, color=colors, capsize=3)
        ax.set_yticks(list(y))
        ax.set_yticklabels(names, fontsize=9)
        ax.invert_yaxis()
        for i, r in enumerate(rows):
            ax.text(r["max_s"] * 1.02 + 0.05, i, f"{r['median_s']:.2f} s ({r['ratio_to_bare_median']:.1f}× import)",
                    va="center", fontsize=8)
        ax.set_xlabel("wall time of a fresh process to the first γ(a) and χ(a) [s]")
        ax.set_xlim(0, max(r["max_s"] for r in rows) * 1.45)
        ax.set_title(f"time to the first result ({os.cpu_count()} shared CPU cores; median of {args.rounds})", fontsize=10)
        ax.grid(axis="x", alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / "first_result.png", dpi=120)
    return rows


if __name__ == "__main__":
    main()
