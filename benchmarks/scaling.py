"""Scaling of jaxcouette's gas solver: time vs batch size (1 ... 10^6) and vs quadrature level,
and the memory peak at the largest batch.

Each (level, batch size, layout) is measured in a fresh subprocess, so that the peak resident
memory (VmHWM from /proc/self/status, falling back to ru_maxrss) belongs to that size alone.
Two layouts are timed:

* ``batched``: ``jax.jit(lambda a: solve_gas(a, alpha=0.5).gamma)`` on the whole array — the
  public call, which solves in blocks of 64 points internally (``lax.map``: bounded memory, each
  block's Newton loop stops on its own);
* ``vmap``: ``jax.jit(jax.vmap(scalar solve))`` — one vectorised Newton loop over the whole batch
  (runs until its slowest point has converged; working set batch x nodes doubles). Up to 10^5.

Usage::

    python benchmarks/scaling.py            # batches 1..10^6, levels fast/default/precise
    python benchmarks/scaling.py --quick    # batches 1..10^3, default level only
    python benchmarks/scaling.py --out out/bench

Writes ``scaling.csv`` and ``scaling.png`` into ``--out``.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import subprocess
import sys

import common

A_LO, A_MAX, ALPHA = 0.63, 2.5, 0.5


def _peak_rss_mib():
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def worker(n, level, layout, repeats):
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np

    import jaxcouette as jc

    rss0 = _peak_rss_mib()
    g = lambda a: jc.solve_gas(a, alpha=ALPHA, rule=level, errors="nan").gamma
    f = jax.jit(g if layout == "batched" else jax.vmap(g))
    a = jnp.asarray(np.random.default_rng(0).uniform(A_LO, A_MAX, n))
    t = common.timed(f, a, repeats=repeats, aot=True)
    ok = float(np.mean(np.isfinite(np.asarray(f(a)))))
    return dict(n=n, level=level, layout=layout, compile_s=t.compile,
                time_s=t.steady, per_point_s=t.steady / n, peak_rss_mib=_peak_rss_mib(), rss_after_import_mib=rss0,
                finite_fraction=ok)


def run_one(n, level, layout, repeats, timeout):
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", json.dumps([n, level, layout, repeats])]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return dict(n=n, level=level, layout=layout, error=f"timeout {timeout}s")
    if p.returncode != 0:
        return dict(n=n, level=level, layout=layout, error=p.stderr.strip().splitlines()[-1][:200] if p.stderr else
                    f"rc={p.returncode}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="out/bench")
    ap.add_argument("--max-n", type=int, default=None, help="largest batch (default 10^6, quick 10^3)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="per-measurement timeout [s]")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args(argv)
    if args.worker is not None:
        print(json.dumps(worker(*json.loads(args.worker))))
        return None
    os.makedirs(args.out, exist_ok=True)
    import jax

    max_n = args.max_n or (10**3 if args.quick else 10**6)
    sizes = [10**k for k in range(0, 7) if 10**k <= max_n]
    levels = ["default"] if args.quick else ["fast", "default", "precise"]
    print(f"# machine: platform={platform.platform()}, cpus={os.cpu_count()}, jax={jax.__version__} "
          "(shared machine: other jobs may run concurrently)")
    rows = []
    plan = []
    for level in levels:
        for n in sizes:
            plan.append((n, level, "batched"))
            # the vmap layout needs ~batch*nodes*8 B per live temporary (GBs at 10^6)
            if 1 < n <= 10**5:
                plan.append((n, level, "vmap"))
    if not args.quick:
        plan = [p for p in plan if p[1] == "default" or p[0] <= 10**4]  # other levels: up to 10^4
    for n, level, layout in plan:
        repeats = 3 if n <= 10**3 else (1 if n <= 10**5 else 0)
        r = run_one(n, level, layout, repeats, args.timeout)
        rows.append(r)
        if "error" in r:
            print(f"{level:8s} {layout:8s} n={n:>8d}: ERROR {r['error']}", flush=True)
        else:
            print(f"{level:8s} {layout:8s} n={n:>8d}: {r['time_s']:.4g} s ({r['per_point_s']:.3g} s/pt), compile "
                  f"{r['compile_s']:.2f} s, peak RSS {r['peak_rss_mib']:.0f} MiB", flush=True)
    keys = ["n", "level", "layout", "compile_s", "time_s", "per_point_s", "peak_rss_mib",
            "rss_after_import_mib", "finite_fraction", "error"]
    with open(os.path.join(args.out, "scaling.csv"), "w", newline="") as fh:
        fh.write(f"# platform={platform.platform()}, cpus={os.cpu_count()}, jax={jax.__version__}\n")
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        w.writerows(rows)
    print()
    print("| level | layout | batch | time [s] | s/point | compile [s] | peak RSS [MiB] |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            print(f"| {r['level']} | {r['layout']} | {r['n']:.0e} | {r['error']} | | | |")
        else:
            print(f"| {r['level']} | {r['layout']} | {r['n']:.0e} | {r['time_s']:.4g} | {r['per_point_s']:.3g} | "
                  f"{r['compile_s']:.2f} | {r['peak_rss_mib']:.0f} |")
    if not args.no_plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        for level in levels:
            for layout, ls in (("batched", "-"), ("vmap", "--")):
                rs = [r for r in rows if r.get("level") == level and r.get("layout") == layout and "error" not in r]
                if rs:
                    ax[0].loglog([r["n"] for r in rs], [r["time_s"] for r in rs], "o" + ls, label=f"{level} {layout}")
                    ax[1].semilogx([r["n"] for r in rs], [r["per_point_s"] * 1e6 for r in rs], "o" + ls,
                                   label=f"{level} {layout}")
        ns = [s for s in sizes]
        ax[0].loglog(ns, [3e-5 * s for s in ns], "k:", lw=0.8, label="linear (30 µs/pt)")
        ax[0].set_xlabel("batch size")
        ax[0].set_ylabel("wall time [s]")
        ax[1].set_xlabel("batch size")
        ax[1].set_ylabel("time per point [µs]")
        for x in ax:
            x.grid(True, which="both", alpha=0.3)
            x.legend(fontsize=7)
        fig.suptitle(f"jaxcouette solve_gas scaling ({os.cpu_count()} CPU cores, shared machine)")
        fig.tight_layout()
        fig.savefig(os.path.join(args.out, "scaling.png"), dpi=120)
    return rows


if __name__ == "__main__":
    main()
