"""DSMC throughput: one system, single run vs ensemble of 4, one vs two (forced host) devices,
float64 vs float32 particles, the kinetic model (``bgk``) vs inelastic hard spheres
(``hard_spheres``: Bird's NTC, the same geometry); and (``--accuracy``) what float32 does to γ, η*, χ.

System: Couette B2 of docs/theory.md §9.5 (gk, α = α12 = 0.5, μ = 2, L = 8, U_w = 20, 100 cells,
Δt = 0.01), ``--particles`` per species. Speed = particle-updates per second of all species and
members (:func:`jaxcouette.dsmc.throughput`, ``jaxcouette/dsmc/diagnostics.py``: the compiled time
loop as ``simulate`` runs it, sampling every 5th step, compilation excluded). Every configuration runs in its own process (two
host devices need ``XLA_FLAGS=--xla_force_host_platform_device_count=2`` before jax starts) and
the configurations are measured in ``--rounds`` interleaved rounds, best round kept (the machine
may be shared). Writes ``dsmc_throughput.csv`` (+ ``.json`` with settings, versions, machine).

    python benchmarks/dsmc_throughput.py [--particles 20000] [--steps 400] [--rounds 2]
    python benchmarks/dsmc_throughput.py --accuracy [--steps 10000]   # float32 vs float64 at B2
    python benchmarks/dsmc_throughput.py --scaling [--before REV] [--sizes 1e4,1e5,1e6] [--repeats 5]

``--hcs [--before REV]``: the homogeneous cooling state (``run_hcs``: gas alone and with a tracer,
hard spheres and the kinetic model, ``--particles`` per species) timed as a whole run after a first
call that compiles it (the second call reuses its tables, so it compiles nothing), with the current
code and, interleaved, with the package of revision REV — e.g. the HCS loop before it ran on
``simulate`` (it drew its tables behind an ``optimization_barrier``). Writes ``dsmc_hcs_speed.csv``.

``--scaling``: cost per particle-update against N (10⁴…10⁶ gas particles, alone or with one tracer
species of as many), both operators, float64 and float32; and the ensemble of ``jaxcouette
compare`` (5 members, (U_w, L_sim) = (7, 10) … (45, 5), 10⁴ particles per species, two tracers)
against the sum of its members run one by one (each with its own event tables). ``--before REV``
measures the same (float64; sizes up to 10⁵ and the ensembles) with the package of git revision
REV (``git archive`` into a temporary directory), interleaved with the current code in one run.
Every measurement: one process per (code, operator, precision, tracer), compilation excluded,
``--repeats`` timed calls, medians of wall and CPU seconds per step (CPU = all threads of the
process; on a shared machine it is less sensitive to the other load). Writes
``dsmc_throughput_scaling.csv`` + ``.json`` (settings, versions, machine).
"""
import argparse
import csv
import json
import os
import subprocess
import sys

CONFIGS = [  # (ensemble, devices, precision, collisions)
    (1, 1, "float64", "bgk"), (4, 1, "float64", "bgk"), (4, 2, "float64", "bgk"),
    (1, 1, "float32", "bgk"), (4, 1, "float32", "bgk"), (4, 2, "float32", "bgk"),
    (1, 1, "float64", "hard_spheres"), (4, 1, "float64", "hard_spheres"),
    (1, 1, "float32", "hard_spheres"),
]


def setup(particles, ensemble, precision, key_offset=0, collisions="bgk"):
    from jaxcouette import dsmc

    E = ensemble
    return dsmc.couette(alpha=0.5, wall_speed=[20.0] * E if E > 1 else 20.0, length=8.0, particles=particles,
                        mass_ratio=2.0, precision=precision, collisions=collisions)


def one(cfg):
    """Measure one configuration in this process (XLA_FLAGS already set by the parent)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxcouette import dsmc

    scene, params = setup(cfg["particles"], cfg["ensemble"], cfg["precision"],
                          collisions=cfg.get("collisions", "bgk"))
    t = dsmc.throughput(scene, params, steps=cfg["steps"], devices=cfg["devices"] if cfg["devices"] > 1 else None)
    print(json.dumps(dict(cfg, updates_per_s=t.updates_per_s, ms_per_step=1e3 * t.seconds_per_step,
                          compile_s=t.compile_seconds)))


COMPARE_RUNS = ((7.0, 10.0), (12.0, 10.0), (20.0, 8.0), (30.0, 6.0), (45.0, 5.0))


def _timed_loop(scene, params, steps, repeats):
    """(wall s/step, CPU s/step, tables), medians of ``repeats`` timed calls of the compiled chunk
    program as :func:`jaxcouette.dsmc.throughput` runs it, after a warm-up that sizes the event
    tables. The current code: ``dsmc.throughput`` itself (its ``tables`` field). An older revision
    (``--before``, without that field): the same measurement written against its run module's
    internals (module-level names, or private with a leading _ in still older ones)."""
    import time

    import jax
    import numpy as np

    from jaxcouette import dsmc

    if "tables" in getattr(dsmc.Throughput, "_fields", ()):
        t = dsmc.throughput(scene, params, steps=steps, repeats=repeats,
                            warmup=min(100, max(10, int(2e7 / (scene.total_particles * params.ensemble_size)))))
        return t.seconds_per_step, t.cpu_seconds_per_step, t.tables
    from jaxcouette.dsmc import run as R
    from jaxcouette.dsmc.step import grow_budgets, table_budgets, table_caps

    def run_fn(name):
        return getattr(R, name, None) or getattr(R, "_" + name)

    params = R.check_params(scene, params)
    E = params.ensemble_shape[0] if params.ensemble_shape else 1
    devs = run_fn("resolve_devices")(None, E)
    E, jp = run_fn("device_params")(params)
    every = scene.sample_every
    call = lambda st, acc, b, n: run_fn("chunk_program")(scene, b, devs, st, acc, jp,  # noqa: E731
                                                         np.int32(n // every), np.int32(every), np.bool_(True))
    st = run_fn("init_program")(scene, jp, run_fn("member_key_array")(0, params))
    acc = run_fn("zeros_acc")(scene, E)
    budgets = table_budgets(scene, params)
    st, acc, mx = call(st, acc, budgets, min(100, max(10, int(2e7 / (scene.total_particles * E)))))  # transient
    for _ in range(6):
        st, acc, mx = call(st, acc, budgets, 25)
        new = grow_budgets(budgets, np.asarray(mx).max(axis=0), scene.species_particles, caps=table_caps(scene))
        if new == budgets:
            break
        budgets = new
    jax.block_until_ready(st)
    n = max(every, steps // every * every)
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        st, acc, _ = call(st, acc, budgets, n)
        jax.block_until_ready(st)
        wall.append((time.perf_counter() - t) / n)
        cpu.append((time.process_time() - c) / n)
    return float(np.median(wall)), float(np.median(cpu)), budgets


def scaling_one(cfg):
    """One process: the sizes of one (operator, precision, tracer), or one compare ensemble and its
    members. Prints one JSON line per measurement."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from jaxcouette import dsmc

    coll, prec, rep, upd = cfg["collisions"], cfg["precision"], cfg["repeats"], cfg["updates"]
    out = dict(code=cfg["code"], collisions=coll, precision=prec)
    if cfg["kind"] == "size":
        for N in cfg["sizes"]:
            scene, params = dsmc.couette(alpha=0.5, wall_speed=20.0, length=8.0, particles=N, precision=prec,
                                         collisions=coll, mass_ratio=2.0 if cfg["tracer"] else None)
            P = scene.total_particles
            w, c, b = _timed_loop(scene, params, max(10, int(upd / P)), rep)
            print(json.dumps(dict(out, kind="size", tracer=cfg["tracer"], particles=N, ensemble=1,
                                  total_particles=P, ms_per_step=1e3 * w, updates_per_s=P / w,
                                  ns_per_update_wall=1e9 * w / P, ns_per_update_cpu=1e9 * c / P,
                                  tables=list(b))), flush=True)
        return
    N = cfg["particles"]
    parts = []
    for run in COMPARE_RUNS + (None,):
        uw, L = run if run else ([u for u, _ in COMPARE_RUNS], [x for _, x in COMPARE_RUNS])
        scene, params = dsmc.couette(alpha=0.5, alpha12=0.5, wall_speed=uw, precision=prec, collisions=coll,
                                     length=np.asarray(L) / dsmc.MEAN_FREE_PATH, particles=N, mass_ratio=(2.0, 0.5))
        P = scene.total_particles * params.ensemble_size
        w, c, b = _timed_loop(scene, params, max(10, int(upd / P)), rep)
        parts.append((w, c))
        row = dict(out, kind="ensemble" if params.ensemble_shape else "member", tracer=2, particles=N,
                   ensemble=params.ensemble_size, total_particles=P, ms_per_step=1e3 * w, updates_per_s=P / w,
                   ns_per_update_wall=1e9 * w / P, ns_per_update_cpu=1e9 * c / P, tables=list(b))
        if params.ensemble_shape:
            sw, sc = sum(p[0] for p in parts[:-1]), sum(p[1] for p in parts[:-1])
            row.update(members_ms_per_step=1e3 * sw, ensemble_over_members_wall=w / sw,
                       ensemble_over_members_cpu=c / sc)
        else:
            row.update(wall_speed=uw, length_sim=L)
        print(json.dumps(row), flush=True)


HCS_CASES = (("hard_spheres", None), ("hard_spheres", 2.0), ("bgk", None), ("bgk", 2.0))


def hcs_one(cfg):
    """One process: run_hcs once to compile, then timed calls with the same tables (medians)."""
    import time

    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from jaxcouette import dsmc

    kw = dict(alpha=0.5, particles=cfg["particles"], steps=cfg["steps"], transient=cfg["steps"] // 5, blocks=8,
              key=0, collisions=cfg["collisions"], mass_ratio=cfg["mass_ratio"])
    first = dsmc.run_hcs(**kw)
    wall, cpu = [], []
    for _ in range(cfg["repeats"]):
        t, c = time.perf_counter(), time.process_time()
        dsmc.run_hcs(**dict(kw, tables=first.budgets))
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    s_per_step = float(np.median(wall)) / cfg["steps"]
    P = cfg["particles"] * (2 if cfg["mass_ratio"] else 1)
    print(json.dumps(dict(cfg, ms_per_step=1e3 * s_per_step, ns_per_update=1e9 * s_per_step / P,
                          cpu_ms_per_step=1e3 * float(np.median(cpu)) / cfg["steps"])), flush=True)


def hcs_speed(args):
    import shutil
    import tempfile

    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    codes = [("now", root)]
    tmp = None
    if args.before:
        tmp = tempfile.mkdtemp(prefix="jaxcouette-before-")
        subprocess.run(f"git -C {root} archive {args.before} jaxcouette | tar -x -C {tmp}", shell=True, check=True)
        codes.insert(0, (f"before ({args.before})", tmp))
    rows = []
    for rnd in range(args.rounds):
        for coll, mu in HCS_CASES:
            for name, path in codes:  # interleaved: before/now of one case one after the other
                cfg = dict(code=name, round=rnd + 1, collisions=coll, mass_ratio=mu, particles=args.particles,
                           steps=args.steps, repeats=args.repeats)
                env = dict(os.environ, PYTHONPATH=path)
                env.pop("XLA_FLAGS", None)
                out = subprocess.run([sys.executable, __file__, "--hcs-one", json.dumps(cfg)], env=env, cwd=here,
                                     capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
                r = json.loads(out)
                rows.append(r)
                print(f"round {r['round']} {r['code']:>20s} {coll:>12s} tracer={mu}: {r['ms_per_step']:8.2f} ms/step "
                      f"(CPU {r['cpu_ms_per_step']:8.2f}) {r['ns_per_update']:7.1f} ns/update", flush=True)
    if tmp:
        shutil.rmtree(tmp, ignore_errors=True)
    import common

    print("\n" + common.machine())
    for what in ("ms_per_step", "cpu_ms_per_step"):  # best round of wall and of CPU time per step
        print(f"best of {args.rounds} rounds, {'wall' if what == 'ms_per_step' else 'CPU (all threads)'} ms/step:")
        best = {}
        for r in rows:
            k = (r["code"], r["collisions"], r["mass_ratio"])
            best[k] = min(best.get(k, float("inf")), r[what])
        for coll, mu in HCS_CASES:
            vals = {c: best[(c, coll, mu)] for c, _ in codes}
            line = "  ".join(f"{c}: {v:.2f}" for c, v in vals.items())
            if len(codes) == 2:
                line += f"  before/now = {vals[codes[0][0]] / vals['now']:.2f}"
            print(f"  {coll:>12s} tracer={mu}: {line}")
    path = common.write_rows(rows, os.path.join(args.out, "dsmc_hcs_speed.csv"), system="HCS alpha = 0.5",
                             particles=args.particles, steps=args.steps, before=args.before,
                             load_at_end=os.getloadavg(), cores=os.cpu_count(),
                             note="shared machine: best of rounds of the median of repeats")
    print(f"wrote {path}")


def scaling(args):
    import shutil
    import tempfile

    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    codes = [("now", root)]
    tmp = None
    if args.before:
        tmp = tempfile.mkdtemp(prefix="jaxcouette-before-")
        subprocess.run(f"git -C {root} archive {args.before} jaxcouette | tar -x -C {tmp}", shell=True, check=True)
        codes.insert(0, (f"before ({args.before})", tmp))
    sizes = [int(float(x)) for x in args.sizes.split(",")]
    jobs = []
    for name, path in codes:
        before = path != root
        for coll in ("bgk", "hard_spheres"):
            for prec in ("float64",) if before else ("float64", "float32"):
                for tracer in (0, 1):
                    sz = [n for n in sizes if n <= 100_000] if before else sizes
                    jobs.append((path, dict(code=name, kind="size", collisions=coll, precision=prec, tracer=tracer,
                                            sizes=sz, repeats=args.repeats, updates=args.updates)))
            jobs.append((path, dict(code=name, kind="ensemble", collisions=coll, precision="float64",
                                    particles=args.ensemble_particles, repeats=args.repeats, updates=args.updates)))
    # interleave the codes: before/now of the same configuration run one after the other
    order = sorted(range(len(jobs)), key=lambda i: (json.dumps({k: v for k, v in jobs[i][1].items()
                                                                if k not in ("code", "sizes")}, sort_keys=True), i))
    rows = []
    for i in order:
        path, cfg = jobs[i]
        env = dict(os.environ, PYTHONPATH=path + os.pathsep + here)
        env.pop("XLA_FLAGS", None)
        res = subprocess.run([sys.executable, __file__, "--scaling-one", json.dumps(cfg)], env=env, cwd=here,
                             capture_output=True, text=True)
        if res.returncode:
            print(res.stderr[-2000:], file=sys.stderr)
            raise SystemExit(f"failed: {cfg}")
        for line in res.stdout.strip().splitlines():
            if line.startswith("{"):
                r = json.loads(line)
                rows.append(r)
                print(f"{r['code']:>16s} {r['collisions']:>12s} {r['precision']:>8s} {r['kind']:>8s} tracer={r['tracer']} "
                      f"N={r['particles']:>8d} E={r['ensemble']}: {r['updates_per_s']:9.3g} upd/s  "
                      f"{r['ns_per_update_wall']:7.1f} ns wall  {r['ns_per_update_cpu']:7.1f} ns CPU per update"
                      + (f"  ensemble/members: wall {r['ensemble_over_members_wall']:.2f}, CPU "
                         f"{r['ensemble_over_members_cpu']:.2f}" if r["kind"] == "ensemble" else ""), flush=True)
    if tmp:
        shutil.rmtree(tmp, ignore_errors=True)
    import common

    print("\n" + common.machine())
    path = common.write_rows(rows, os.path.join(args.out, "dsmc_throughput_scaling.csv"), system="B2 (sizes); compare ensemble",
                             sizes=sizes, repeats=args.repeats, updates_per_measurement=args.updates,
                             before=args.before, load_at_end=os.getloadavg(), cores=os.cpu_count(),
                             note="shared machine: medians of repeats; CPU time = all threads of the process")
    print(f"wrote {path}")


def accuracy(args):
    """float32 vs float64 at B2 (4-member ensembles, the same member keys): γ, η*, χ."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from jaxcouette import dsmc
    from jaxcouette.metadata import machine_line, run_metadata

    rows = []
    for prec in ("float64", "float32"):
        scene, params = setup(args.particles, 4, prec)
        r = dsmc.simulate(scene, params, key=3, steps=args.steps, transient=(3 * args.steps) // 8,
                          blocks=10, progress=True)
        m = dsmc.measure(r)
        for i in range(4):
            rows.append(dict(precision=prec, member=i, wall_s=r.wall_time,
                             **{k: float(np.ravel(getattr(m, k)[i])[0]) for k in
                                ("a", "a_err", "gamma", "gamma_err", "eta", "eta_err", "chi", "chi_err")}))
    print(machine_line())
    print(f"B2, {args.particles} particles/species, {args.steps} steps, 4 members per precision (same keys)")
    print(f"{'':9s} " + " ".join(f"{k:>17s}" for k in ("a", "gamma", "eta*", "chi")) + "   wall s")
    means = {}
    for prec in ("float64", "float32"):
        sel = [r for r in rows if r["precision"] == prec]
        means[prec] = {}
        cells = []
        for k in ("a", "gamma", "eta", "chi"):
            v = np.array([r[k] for r in sel])
            e = np.sqrt(np.sum(np.array([r[k + "_err"] for r in sel]) ** 2)) / len(sel)
            means[prec][k] = (v.mean(), e)
            cells.append(f"{v.mean():9.5f} ± {e:.5f}")
        print(f"{prec:9s} " + " ".join(cells) + f"   {sel[0]['wall_s']:.0f}")
    diff = []
    for k in ("a", "gamma", "eta", "chi"):
        (m64, e64), (m32, e32) = means["float64"][k], means["float32"][k]
        diff.append(f"{m32 - m64:+9.5f} ({(m32 - m64) / np.hypot(e64, e32):+.1f}σ)")
    print(f"{'32 − 64':9s} " + " ".join(f"{d:>17s}" for d in diff))
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "dsmc_float32_accuracy.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(os.path.join(args.out, "dsmc_float32_accuracy.json"), "w") as f:
        json.dump(run_metadata(system="B2", particles=args.particles, steps=args.steps, members=4), f, indent=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=20_000, help="particles per species")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--accuracy", action="store_true", help="float32 vs float64 results at B2 instead")
    ap.add_argument("--collisions", default="all", choices=("all", "bgk", "hard_spheres"),
                    help="which operator's rows to measure")
    ap.add_argument("--scaling", action="store_true", help="cost per update vs N, gas alone/with tracer, ensembles")
    ap.add_argument("--before", default=None, help="--scaling: also time this git revision (interleaved)")
    ap.add_argument("--sizes", default="1e4,1e5,1e6", help="--scaling: gas particles")
    ap.add_argument("--repeats", type=int, default=5, help="--scaling: timed calls per measurement (median)")
    ap.add_argument("--updates", type=float, default=1e7, help="--scaling: particle-updates per timed call")
    ap.add_argument("--ensemble-particles", type=int, default=10_000, help="--scaling: per species and member")
    ap.add_argument("--hcs", action="store_true", help="time run_hcs (and --before REV's), interleaved")
    ap.add_argument("--hcs-one", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--scaling-one", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--out", default="out")
    args = ap.parse_args()
    if args.one:
        return one(json.loads(args.one))
    if args.scaling_one:
        return scaling_one(json.loads(args.scaling_one))
    if args.hcs_one:
        return hcs_one(json.loads(args.hcs_one))
    if args.hcs:
        return hcs_speed(args)
    if args.scaling:
        return scaling(args)
    if args.accuracy:
        return accuracy(args)
    best = {}
    for rnd in range(args.rounds):
        for E, D, prec, coll in CONFIGS:
            if args.collisions not in ("all", coll):
                continue
            cfg = dict(ensemble=E, devices=D, precision=prec, collisions=coll, particles=args.particles,
                       steps=args.steps)
            env = dict(os.environ)
            if D > 1:
                env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={D}"
            out = subprocess.run([sys.executable, __file__, "--one", json.dumps(cfg)], env=env,
                                 capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
            r = json.loads(out)
            k = (E, D, prec, coll)
            if k not in best or r["updates_per_s"] > best[k]["updates_per_s"]:
                best[k] = r
            print(f"round {rnd + 1}: {coll}, ensemble {E}, {D} device(s), {prec}: "
                  f"{r['updates_per_s']:.3g} updates/s",
                  flush=True)
    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxcouette.metadata import machine_line, run_metadata

    print("\n" + machine_line())
    print(f"B2 system, {args.particles} particles per species (gas + impurity), {args.steps} timed steps, "
          f"best of {args.rounds} interleaved rounds")
    cores = os.cpu_count() or 1
    print(f"{'collisions':>12s} {'ensemble':>8s} {'devices':>7s} {'precision':>9s} {'updates/s':>10s} "
          f"{'per core':>9s} {'ms/step':>8s} {'vs single f64':>13s} {'compile s':>9s}   ({cores} cores)")
    rows = []
    for E, D, prec, coll in CONFIGS:
        if (E, D, prec, coll) not in best:
            continue
        r = best[(E, D, prec, coll)]
        base = best.get((1, 1, "float64", coll), r)["updates_per_s"]
        r["speedup"] = r["updates_per_s"] / base
        r["updates_per_s_per_core"] = r["updates_per_s"] / cores
        rows.append(r)
        print(f"{coll:>12s} {E:8d} {D:7d} {prec:>9s} {r['updates_per_s']:10.3g} {r['updates_per_s_per_core']:9.3g} "
              f"{r['ms_per_step']:8.2f} {r['speedup']:13.2f} {r['compile_s']:9.1f}")
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "dsmc_throughput.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(os.path.join(args.out, "dsmc_throughput.json"), "w") as f:
        json.dump(run_metadata(system="B2", particles=args.particles, steps=args.steps, rounds=args.rounds), f,
                  indent=1)


if __name__ == "__main__":
    main()
