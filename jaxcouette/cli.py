r"""``jaxcouette`` command-line interface.

Subcommands::

    jaxcouette figures --out DIR [--no-dsmc]      # seed paper Figs. 1(a,b), 2(a,b): PNG + CSV + JSON
    jaxcouette sweep gas --alpha 0.5 --a-min 0.62 --a-max 2 --points 200 --out sweep.csv
    jaxcouette sweep impurity --alpha 0.5 --mass-ratio 2 --out imp.csv
    jaxcouette fit data.csv [--params alpha|z|alpha,alpha12] [--out estimates.json]  # + estimates_residuals.png
    jaxcouette simulate --alpha 0.5 --wall-speed 20 --length 8 --mass-ratio 2 --out run.json   # run B2
    jaxcouette simulate ... --checkpoint run.ckpt.npz      # restart file; the same command again resumes it
    jaxcouette simulate ... --collisions hard_spheres      # inelastic hard spheres instead of the model
    jaxcouette compare --out DIR [--particles 10000] [--steps 8000]   # model vs hard spheres: CSV, JSON, PNG
    jaxcouette kinetic --alpha 0.5 --wall-speed 20 --length 8 --mass-ratio 2 --out b2   # deterministic solver

``sweep`` accepts a comma-separated list for one of the parameters (``--alpha 0.3,0.5,0.7`` or, for the
impurity, ``--mass-ratio``, ``--alpha12``, ``--size-ratio``): the CSV then has one row per (value, a).
Errors in the arguments or from the library print one line ``jaxcouette: error: <message>`` on stderr
and exit with status 2.  The CLI enables float64 (``jax_enable_x64``) itself.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

import numpy as np

PROG = "jaxcouette"


class CLIError(Exception):
    """An argument error (printed as one line, exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump; main() prints and returns 2
        raise CLIError(message)


def _versions():
    from .metadata import run_metadata

    m = run_metadata()
    return {"versions": m["versions"], "machine": m["machine"], "time": m["time"]}


def _floats(text):
    try:
        vals = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or a comma-separated list, got {text!r}")
    if not vals:
        raise argparse.ArgumentTypeError("empty list")
    return vals


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}")
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _jsonable(x):
    from .metadata import jsonable

    return jsonable(x)

# -------------------------------------------------------------------------------- figures
def cmd_figures(args):
    from . import figures

    if args.points < 10:
        raise CLIError("--points must be >= 10")
    figures.make_figures(args.out, dsmc=not args.no_dsmc, particles=args.particles, steps=args.steps,
                         key=args.key, points=args.points, a_max=args.a_max,
                         cache=args.cache or figures.CACHE_FILE, progress=True,
                         kinetic=None if args.kinetic == "none" else args.kinetic)
    if args.save_cache:
        if args.no_dsmc:
            raise CLIError("--save-cache needs a DSMC run (drop --no-dsmc)")
        import csv

        with open(pathlib.Path(args.out) / "dsmc.csv") as f:
            pts = [{k: (float(v) if k not in ("particles", "steps", "key") else int(v))
                    for k, v in row.items()} for row in csv.DictReader(f)]
        figures.save_cache(pts, args.save_cache, dict(
            alpha=figures.ALPHA, model="gk", particles=args.particles, steps=args.steps, key=args.key,
            runs=[list(r) for r in figures.DSMC_RUNS]))
        print(f"[figures] wrote the DSMC cache {args.save_cache}")
    return 0


# ---------------------------------------------------------------------------------- sweep
def cmd_sweep(args):
    imp = args.system == "impurity"
    lists = {"alpha": args.alpha}
    if imp:
        if args.mass_ratio is None:
            raise CLIError("sweep impurity needs --mass-ratio")
        lists.update(mass_ratio=args.mass_ratio, alpha12=args.alpha12 or [None],
                     size_ratio=args.size_ratio)
    else:
        for name in ("mass_ratio", "alpha12"):
            if getattr(args, name) is not None:
                raise CLIError(f"--{name.replace('_', '-')} applies to 'sweep impurity' only")
    multi = [k for k, v in lists.items() if len(v) > 1]
    if len(multi) > 1:
        raise CLIError(f"only one parameter may take several values, got {', '.join(multi)}")
    if args.points < 2:
        raise CLIError("--points must be >= 2")
    scan = multi[0] if multi else None
    combos = []
    for v in lists[scan] if scan else [None]:
        c = {k: vals[0] for k, vals in lists.items()}
        if scan:
            c[scan] = v
        combos.append(c)

    from . import sweep

    out = pathlib.Path(args.out)
    if out.suffix.lower() != ".csv":
        out = out.with_suffix(".csv") if out.suffix else out / "sweep.csv"
    param_cols = list(lists)
    columns, info = {}, []
    t0 = time.perf_counter()
    for i, c in enumerate(combos):
        a, cp = sweep.shear_grid(alpha=c["alpha"], model=args.model, a_min=args.a_min, a_max=args.a_max,
                                 points=args.points, with_threshold=False)
        label = ", ".join(f"{k} = {v:g}" for k, v in c.items() if v is not None)
        print(f"[sweep {i + 1}/{len(combos)}] {args.system}: {label}; a_c = {float(cp.a_c):.6f}, "
              f"a_th = {float(cp.a_th):.6f}; {a.size} shear rates in [{a[0]:.6g}, {a[-1]:.6g}] ...", flush=True)
        t1 = time.perf_counter()
        block = {k: np.full_like(a, np.nan if c[k] is None else c[k]) for k in param_cols}
        block.update(sweep.gas_table(a, alpha=c["alpha"], model=args.model))
        if imp:
            it = sweep.impurity_table(a, alpha=c["alpha"], alpha12=c["alpha12"], mass_ratio=c["mass_ratio"],
                                      size_ratio=c["size_ratio"], model=args.model)
            block["gas_result"] = block.pop("result")
            block.update({k: it[k] for k in sweep.IMPURITY_COLUMNS})
        block["converged"] = (block["result"] == 0).astype(float)
        for k, v in block.items():
            columns.setdefault(k, []).append(v)
        print(f"[sweep {i + 1}/{len(combos)}]   done in {time.perf_counter() - t1:.2f} s, "
              f"{int(block['converged'].sum())}/{a.size} converged", flush=True)
        info.append(dict(c, z=float(cp.z), a_c=float(cp.a_c), a_th=float(cp.a_th), gamma_c=float(cp.gamma_c),
                         a_min=float(a[0]), a_max=float(a[-1])))
    columns = {k: np.concatenate(v) for k, v in columns.items()}
    csv, side = sweep.write_table(columns, out, system=args.system, model=args.model, points=args.points,
                                  scanned=scan, parameters=info, seconds=time.perf_counter() - t0,
                                  command=" ".join([PROG] + list(args.argv)))
    print(f"wrote {csv} ({columns['a'].size} rows) and {side}")
    return 0


# ------------------------------------------------------------------------------------ fit
#: CSV columns read by ``jaxcouette fit`` (one row per shear rate); mass_ratio/size_ratio constant
FIT_COLUMNS = ("a", "a_err", "gamma", "gamma_err", "chi", "chi_err", "cov_a_gamma", "cov_a_chi", "cov_gamma_chi")


def _read_csv(path):
    path = pathlib.Path(path)
    if not path.exists():
        raise CLIError(f"no such file: {path}")
    arr = np.genfromtxt(path, delimiter=",", names=True, dtype=float, encoding="utf-8")
    if arr.dtype.names is None:
        raise CLIError(f"{path}: expected a CSV file with a header line")
    arr = np.atleast_1d(arr)
    data = {n.strip(): np.asarray(arr[n], dtype=float) for n in arr.dtype.names}
    for need in ("a",):
        if need not in data:
            raise CLIError(f"{path}: missing column '{need}' (have {', '.join(data)})")
    if "gamma" not in data and "chi" not in data:
        raise CLIError(f"{path}: need a 'gamma' and/or 'chi' column")
    return data


def cmd_fit(args):
    data = _read_csv(args.data)
    try:
        from .fit import fit_restitution, plot_fit
    except ImportError as e:
        print(f"{PROG}: error: fitting is unavailable: jaxcouette.fit.fit_restitution could not be "
              f"imported ({e})", file=sys.stderr)
        return 1
    params = tuple(p.strip() for p in args.params.split(",") if p.strip())
    fdata = {k: data[k] for k in FIT_COLUMNS if k in data}
    ignored = [k for k in data if k not in FIT_COLUMNS and k not in ("mass_ratio", "size_ratio")]
    for name in ("mass_ratio", "size_ratio"):  # scalars: flag, else a constant CSV column
        v = getattr(args, name)
        if v is None and name in data:
            u = np.unique(data[name])
            if len(u) != 1:
                raise CLIError(f"column '{name}' must be constant (one impurity), got {u.tolist()}")
            v = float(u[0])
        if v is not None:
            fdata[name] = v
    kw = dict(params=params, model=args.model, errors_in_a=args.errors_in_a, level=args.level,
              intervals=not args.no_intervals,
              max_ambiguity=None if args.max_ambiguity <= 0 else args.max_ambiguity)
    for name in ("alpha", "alpha12", "z"):
        if getattr(args, name) is not None:
            kw[name] = getattr(args, name)
    print(f"[fit] {len(data['a'])} points from {args.data}, columns {', '.join(k for k in data if k not in ignored)}"
          + (f" (ignored: {', '.join(ignored)})" if ignored else "")
          + f"; fitting {', '.join(params)} ({args.model}) ...", flush=True)
    t0 = time.perf_counter()
    res = fit_restitution(fdata, **kw)
    print(f"[fit] done in {time.perf_counter() - t0:.2f} s: {'converged' if res.converged else 'NOT converged'} "
          f"after {res.iterations} evaluations; errors in a: {res.errors_in_a}")
    for k in res.names:
        iv = "" if res.intervals is None else (f"   profile {100 * res.level:.1f} % interval "
                                               f"[{res.intervals[k][0]:.6g}, {res.intervals[k][1]:.6g}]")
        print(f"  {k} = {res.params[k]:.6g} ± {res.stderr[k]:.3g}{iv}")
    print(f"  chi2 = {res.loss:.4g} for {res.dof} degrees of freedom, p = {res.p_value:.3g}")
    print("  pulls (residual / sigma):  a      " + "  ".join(f"{o:>8}" for o in res.observables) + "  ambiguity")
    for i, a in enumerate(data["a"]):
        print(f"    {a:10.5g}  " + "  ".join(f"{v:8.3f}" for v in res.pulls[i]) + f"  {res.ambiguity[i]:9.3g}")
    for n in res.notes:
        print(f"  note: {n}")
    if args.out:
        out = pathlib.Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        est = _jsonable(res)
        meta = dict(data=str(args.data), params=list(params), model=args.model,
                    mass_ratio=fdata.get("mass_ratio"), size_ratio=fdata.get("size_ratio"),
                    alpha=args.alpha, alpha12=args.alpha12, z=args.z, errors_in_a=args.errors_in_a,
                    result=est, **_versions())
        out.write_text(json.dumps(meta, indent=2))
        png = plot_fit(res, fdata, out.with_name(out.stem + "_residuals.png"), title=pathlib.Path(args.data).name)
        print(f"wrote {out} and {png}")
    return 0


def _checkpoint_every(text):
    """--checkpoint-every: a number of seconds, or 'N steps'."""
    try:
        return float(text)
    except ValueError:
        return text  # 'N steps' / 'X s', checked by dsmc.simulate (one error message)


# ------------------------------------------------------------------------------- simulate
def _print_measurement(m):
    keys = ["a", "gamma", "eta", "N", "M", "Pyy", "kappa", "phi"]
    for k in keys:
        print(f"  {k:>6} = {float(getattr(m, k)): .5f} ± {float(getattr(m, k + '_err')):.5f}")
    for j, mu in enumerate(np.atleast_1d(m.params.mass_ratio)):
        print(f"  impurity mu = {mu:g}:")
        for k in ("chi", "eta1", "N1", "M1", "Pyy1", "kappa1", "phi1"):
            v, e = np.atleast_1d(getattr(m, k))[j], np.atleast_1d(getattr(m, k + "_err"))[j]
            print(f"  {k:>6} = {float(v): .5f} ± {float(e):.5f}")


def cmd_simulate(args):
    from . import dsmc
    from .metadata import run_metadata

    if args.resume:
        print(f"[simulate] resuming {args.resume} ...", flush=True)
        res = dsmc.resume(args.resume, progress=True)
        m = dsmc.measure(res)
        settings = dict(resumed_from=str(args.resume), scene=res.scene.to_dict(),
                        params=res.params.to_dict(), steps=res.steps)
    else:
        if args.alpha is None or args.wall_speed is None:
            raise CLIError("simulate needs --alpha and --wall-speed (or --resume CHECKPOINT)")
        length = args.length
        if args.l_sim is not None:
            if length is not None:
                raise CLIError("give either --length or --l-sim (the same: simulation units), not both")
            length = args.l_sim
        if length is None:
            length = 8.0
        kind = "inelastic hard spheres" if args.collisions == "hard_spheres" else "kinetic model"
        print(f"[simulate] Couette DSMC ({kind}): alpha = {args.alpha:g}, U_w = {args.wall_speed:g}, "
              f"length = {length:.4g} ({length / dsmc.MEAN_FREE_PATH:.4g} mean free paths), "
              f"{args.particles} particles, {args.steps} steps, {args.precision}"
              + (f", impurity mu = {args.mass_ratio:g}" if args.mass_ratio is not None else "") + " ...",
              flush=True)
        m, res = dsmc.run_couette(alpha=args.alpha, wall_speed=args.wall_speed, length=length,
                                  particles=args.particles, steps=args.steps, key=args.key,
                                  mass_ratio=args.mass_ratio, size_ratio=args.size_ratio,
                                  alpha12=args.alpha12, model=args.model, precision=args.precision,
                                  checkpoint=args.checkpoint, checkpoint_every=args.checkpoint_every,
                                  progress=True, return_result=True, collisions=args.collisions)
        settings = dict(alpha=args.alpha, wall_speed=args.wall_speed, length=length,
                        mean_free_paths=length / dsmc.MEAN_FREE_PATH, particles=args.particles, steps=args.steps,
                        key=args.key, mass_ratio=args.mass_ratio, size_ratio=args.size_ratio,
                        alpha12=args.alpha12, model=args.model, precision=args.precision,
                        collisions=args.collisions, command=" ".join([PROG] + list(args.argv)))
    _print_measurement(m)
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = run_metadata(**settings)
    out.write_text(json.dumps(_jsonable(dict(meta, results=m.rows()[0], measurement=m.to_dict(),
                                             wall_time=res.wall_time)), indent=2))
    print(f"wrote {out}")
    return 0


def cmd_compare(args):
    from .comparison import COMPARE_RUNS, compare_hard_spheres

    runs = COMPARE_RUNS
    if args.wall_speeds is not None or args.l_sim is not None:
        uw = args.wall_speeds or [u for u, _ in COMPARE_RUNS]
        ls = args.l_sim or [L for _, L in COMPARE_RUNS]
        if len(ls) == 1:
            ls = ls * len(uw)
        if len(ls) != len(uw):
            raise CLIError(f"--l-sim needs one value or one per wall speed ({len(uw)}), got {len(ls)}")
        runs = tuple(zip(uw, ls))
    print(f"[compare] hard spheres vs kinetic model: alpha = alpha12 = {args.alpha:g}, omega = 1, "
          f"mu = 2, 0.5; runs (U_w, L_sim) = {list(runs)}; {args.particles} particles/species, "
          f"{args.steps} steps ...", flush=True)
    r = compare_hard_spheres(out=args.out, alpha=args.alpha, runs=runs, particles=args.particles,
                             steps=args.steps, key=args.key, kinetic_model=not args.no_kinetic_model,
                             figures=not args.no_figures, progress=True)
    for name, s in r.summary.items():
        print(f"{name:26s} " + "  ".join(f"{k}: {v['mean_rel_diff'] * 100:.1f}%" for k, v in s.items()))
    for p in r.paths:
        print(f"wrote {p}")
    return 0


# -------------------------------------------------------------------------------- kinetic
def cmd_kinetic(args):
    from . import kinetic

    presets = {"fast": kinetic.FAST, "default": kinetic.DEFAULT, "fine": kinetic.FINE}
    disc = presets[args.grid]
    over = {k: getattr(args, k) for k in ("cells", "vx", "vy", "tol") if getattr(args, k) is not None}
    if args.fast_compile:
        over["fast_compile"] = True
    if over:
        import dataclasses

        disc = dataclasses.replace(disc, **over)
    one = lambda v: None if v is None else (v[0] if len(v) == 1 else v)  # noqa: E731
    mu = args.mass_ratio
    if mu is not None and len(mu) == 1:
        mu = mu[0]
    print(f"[kinetic] alpha = {args.alpha:g} ({args.model}), U_w = {args.wall_speed}, length = {args.length}, "
          f"grid {disc.cells} cells x {disc.vx} v_x x {disc.vy} v_y" + (f", tracers mu = {mu}" if mu is not None else "")
          + " ...", flush=True)
    r = kinetic.solve_couette(alpha=args.alpha, wall_speed=one(args.wall_speed), length=one(args.length),
                              wall_temperature=one(args.wall_temperature),
                              wall_temperature_lower=one(args.wall_temperature_lower),
                              wall_temperature_upper=one(args.wall_temperature_upper),
                              wall_velocity_lower=one(args.wall_velocity_lower),
                              wall_velocity_upper=one(args.wall_velocity_upper), mass_ratio=mu,
                              size_ratio=args.size_ratio, alpha12=args.alpha12, model=args.model, discretisation=disc,
                              error_estimate=not args.no_error_estimate, progress=True)
    print(r.table(theory=not args.no_theory))
    planes = args.distributions if args.distributions is not None else [0.0]
    for p in r.save(args.out, distributions=planes):
        print(f"wrote {p}")
    return 0


# ---------------------------------------------------------------------------------- parser
def build_parser():
    p = _Parser(prog=PROG, description="Nonlinear Couette flow of a granular gas and a granular "
                                       "impurity (BGK-type kinetic model): theory, fits, DSMC of the "
                                       "model and of inelastic hard spheres, figures. Physics reference: "
                                       "docs/theory.md.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    f = sub.add_parser("figures", help="reproduce the seed paper's Figs. 1(a,b), 2(a,b)",
                       description="The seed paper's Figs. 1(a,b), 2(a,b): theory lines on both branches "
                                   "(a_th, a_c marked) and DSMC symbols of a fresh kinetic-model run (six wall "
                                   "speeds, tracers mu = 2 and 0.5), as PNG + CSV + JSON in --out.")
    f.add_argument("--out", required=True, help="output directory")
    f.add_argument("--no-dsmc", action="store_true", help="use the shipped cached DSMC data set")
    f.add_argument("--particles", type=_positive_int, default=5000, help="DSMC particles per species")
    f.add_argument("--steps", type=_positive_int, default=4000, help="DSMC steps per run")
    f.add_argument("--key", type=int, default=0, help="DSMC random seed")
    f.add_argument("--points", type=int, default=240, help="theory grid size")
    f.add_argument("--a-max", type=float, default=1.8, help="largest shear rate a of the theory lines")
    f.add_argument("--cache", default=None, help="cached DSMC JSON to use with --no-dsmc")
    f.add_argument("--save-cache", default=None, metavar="JSON", help="also store the DSMC points here")
    f.add_argument("--kinetic", default="cached", choices=["cached", "run", "none"],
                   help="kinetic-solver lines: the shipped ones (default), solved now (minutes), or none")
    f.set_defaults(func=cmd_figures)

    s = sub.add_parser("sweep", help="theory over a grid of shear rates a",
                       description="Exact bulk theory (gas: gamma, rheology, heat flux; impurity: chi and its "
                                   "rheology) on a grid of reduced shear rates a, as CSV + JSON sidecar.")
    s.add_argument("system", choices=["gas", "impurity"])
    s.add_argument("--alpha", type=_floats, default=[0.5], help="restitution α (or a comma list)")
    s.add_argument("--mass-ratio", type=_floats, default=None, help="impurity μ = m1/m2 (or a list)")
    s.add_argument("--alpha12", type=_floats, default=None, help="impurity α12 (default α; or a list)")
    s.add_argument("--size-ratio", type=_floats, default=[1.0], help="impurity ω = d1/d2 (or a list)")
    s.add_argument("--model", default="gk", choices=["gk", "viscosity"],
                   help="collision-frequency preset (docs/theory.md §2; default gk)")
    s.add_argument("--a-min", type=float, default=None, help="smallest a (default: just above a_c)")
    s.add_argument("--a-max", type=float, default=2.0, help="largest a (default 2)")
    s.add_argument("--points", type=int, default=200, help="number of shear rates (default 200)")
    s.add_argument("--out", default="sweep.csv", help="CSV path (a .json sidecar is written next to it)")
    s.set_defaults(func=cmd_sweep)

    t = sub.add_parser("fit", help="estimate model parameters from measured γ(a) [, χ(a)] with errors in a")
    t.add_argument("data", help="CSV with columns a[,a_err],gamma[,gamma_err][,chi,chi_err]"
                                "[,cov_a_gamma][,cov_a_chi][,cov_gamma_chi][,mass_ratio][,size_ratio]")
    t.add_argument("--params", default="alpha",
                   help="comma-separated parameters to fit from alpha, alpha12, mass_ratio, size_ratio, z "
                        "(default alpha; gas data determine z only)")
    t.add_argument("--model", default="gk", choices=["gk", "viscosity"],
                   help="collision-frequency preset of the theory fitted (default gk)")
    t.add_argument("--mass-ratio", type=float, default=None, help="impurity μ (for χ data)")
    t.add_argument("--size-ratio", type=float, default=None, help="impurity ω (for χ data)")
    t.add_argument("--alpha", type=float, default=None, help="fixed gas α when it is not fitted")
    t.add_argument("--z", type=float, default=None, help="fixed z = ζ/ν when neither α nor z is fitted")
    t.add_argument("--alpha12", type=float, default=None, help="fixed α12 when it is not fitted")
    t.add_argument("--errors-in-a", default="profile", choices=["profile", "effective"],
                   help="likelihood with errors in a: exact profile (default) or effective variance")
    t.add_argument("--level", type=float, default=0.6827, help="confidence level of the profile intervals")
    t.add_argument("--no-intervals", action="store_true", help="skip the profile-likelihood intervals")
    t.add_argument("--max-ambiguity", type=float, default=0.25,
                   help="refuse γ < 0 points whose ambiguity exceeds this (<= 0: never refuse)")
    t.add_argument("--out", default=None,
                   help="write the estimates to this JSON, and the residual plot beside it (<stem>_residuals.png)")
    t.set_defaults(func=cmd_fit)

    m = sub.add_parser("simulate", help="one Couette DSMC run: kinetic model or inelastic hard spheres",
                       description="One Couette DSMC run between diffuse walls: the BGK-type kinetic model "
                                   "with drag (--collisions bgk, default) or inelastic hard spheres "
                                   "(--collisions hard_spheres: Bird's no-time-counter scheme, Boltzmann-Lorentz "
                                   "tracers; --model then only chooses the nu2 of the reduction). Prints and "
                                   "writes (--out, JSON) the bulk a, gamma, rheology and, with --mass-ratio, "
                                   "the tracer's chi, with error bars.")
    m.add_argument("--alpha", type=float, default=None, help="gas restitution α in (0, 1]")
    m.add_argument("--wall-speed", type=float, default=None,
                   help="relative wall speed U_w in (k_B T_w/m2)^½ (T_w = 1)")
    m.add_argument("--length", type=float, default=None,
                   help="plate separation L in simulation units, λ/√2 (λ the mean free path; default 8 = run B2, "
                        "5.66 mean free paths) — the length of dsmc.couette / dsmc.run_couette")
    m.add_argument("--l-sim", type=float, default=None, help="the same as --length (older name)")
    m.add_argument("--particles", type=_positive_int, default=20_000, help="gas particles (and per impurity)")
    m.add_argument("--steps", type=_positive_int, default=8000, help="steps (the first 3/8 are the transient)")
    m.add_argument("--mass-ratio", type=float, default=None,
                   help="impurity μ = m1/m2 (one tracer, scalar results; no impurity if omitted)")
    m.add_argument("--size-ratio", type=float, default=1.0, help="impurity ω = d1/d2")
    m.add_argument("--alpha12", type=float, default=None, help="impurity–gas restitution α12 (default α)")
    m.add_argument("--model", default="gk", choices=["gk", "viscosity"], help="collision-frequency preset")
    m.add_argument("--key", type=int, default=0, help="random seed (same seed, same bits)")
    m.add_argument("--precision", default="float64", choices=["float64", "float32"],
                   help="particle state precision (cell sums stay float64)")
    m.add_argument("--checkpoint", default=None, metavar="NPZ",
                   help="write a restart file during the run; the same command again resumes it")
    m.add_argument("--checkpoint-every", default=300.0, type=_checkpoint_every, metavar="S|'N steps'",
                   help="restart-file interval: seconds (default 300) or 'N steps'")
    m.add_argument("--resume", default=None, metavar="NPZ", help="continue a run from its restart file")
    m.add_argument("--collisions", default="bgk", choices=["bgk", "hard_spheres"],
                   help="bgk: the BGK-type kinetic model with drag; hard_spheres: inelastic hard spheres "
                        "(Bird's NTC; --model then fixes only the reduction of a, γ, η*, ...)")
    m.add_argument("--out", default="results.json", help="JSON with the measurement and the settings")
    m.set_defaults(func=cmd_simulate)

    c = sub.add_parser("compare", help="Couette DSMC of inelastic hard spheres vs the kinetic model",
                       description="Hard-sphere DSMC, kinetic-model DSMC and the theory of both presets at "
                                   "the measured a (seed parameters, tracers mu = 2 and 0.5), as CSV + JSON "
                                   "+ figures in --out.")
    c.add_argument("--out", required=True, help="output directory")
    c.add_argument("--alpha", type=float, default=0.5, help="alpha = alpha12 (seed: 0.5)")
    c.add_argument("--wall-speeds", type=_floats, default=None, help="U_w list (default 7,12,20,30,45)")
    c.add_argument("--l-sim", type=_floats, default=None,
                   help="plate separations L in simulation units (λ/√2), a list or one value")
    c.add_argument("--particles", type=_positive_int, default=10_000, help="particles per species")
    c.add_argument("--steps", type=_positive_int, default=8000, help="time steps per run")
    c.add_argument("--key", type=int, default=0, help="random seed")
    c.add_argument("--no-kinetic-model", action="store_true", help="skip the kinetic-model DSMC")
    c.add_argument("--no-figures", action="store_true", help="write CSV and JSON only")
    c.set_defaults(func=cmd_compare)

    k = sub.add_parser("kinetic", help="deterministic kinetic solution of the whole channel (no noise)",
                       description="The kinetic model the DSMC simulates, solved deterministically in the whole "
                                   "channel between diffuse walls (Knudsen layers included): prints the bulk "
                                   "fields (the DSMC's reduction) with their discretisation-error estimates beside "
                                   "the bulk theory at the measured a, and writes <out>.json (everything + settings "
                                   "+ versions), <out>_bulk.csv, <out>_profiles.csv and <out>_distribution_y<y>.csv.")
    k.add_argument("--alpha", type=float, required=True, help="gas restitution α in (0, 1]")
    k.add_argument("--wall-speed", type=_floats, default=None,
                   help="relative wall speed U_w (walls at -U_w/2, +U_w/2); a comma list: one channel each")
    k.add_argument("--length", type=_floats, default=[8.0], help="plate separation L in λ/√2 (default 8 = run B2)")
    k.add_argument("--wall-temperature", type=_floats, default=[1.0], help="both walls' temperature (default 1)")
    k.add_argument("--wall-temperature-lower", type=_floats, default=None, help="lower wall's temperature")
    k.add_argument("--wall-temperature-upper", type=_floats, default=None, help="upper wall's temperature")
    k.add_argument("--wall-velocity-lower", type=_floats, default=None, help="lower wall's x-velocity")
    k.add_argument("--wall-velocity-upper", type=_floats, default=None, help="upper wall's x-velocity")
    k.add_argument("--mass-ratio", type=_floats, default=None, help="tracer μ (a comma list: several species)")
    k.add_argument("--size-ratio", type=float, default=1.0, help="tracer ω = d1/d2")
    k.add_argument("--alpha12", type=float, default=None, help="tracer–gas restitution α12 (default α)")
    k.add_argument("--model", default="gk", choices=["gk", "viscosity"], help="collision-frequency preset")
    k.add_argument("--grid", default="default", choices=["fast", "default", "fine"], help="discretisation preset")
    k.add_argument("--cells", type=_positive_int, default=None, help="cells across the channel")
    k.add_argument("--vx", type=_positive_int, default=None, help="v_x nodes")
    k.add_argument("--vy", type=_positive_int, default=None, help="v_y nodes (even)")
    k.add_argument("--tol", type=float, default=None, help="iteration tolerance (relative sweep residual)")
    k.add_argument("--fast-compile", action="store_true",
                   help="compile without XLA's backend optimisation (quicker start, slower run: small grids)")
    k.add_argument("--no-error-estimate", action="store_true", help="skip the coarser grid of the error estimate")
    k.add_argument("--no-theory", action="store_true", help="print the table without the bulk theory at the measured a")
    k.add_argument("--distributions", type=_floats, default=None,
                   help="planes y (comma list) at which to write the distributions (default: the centre, 0)")
    k.add_argument("--out", default="kinetic", help="output prefix")
    k.set_defaults(func=cmd_kinetic)
    return p


def main(argv=None):
    import jax

    jax.config.update("jax_enable_x64", True)
    from . import cache
    from ._config import PrecisionError

    cache.configure()  # the persistent compilation cache (jaxcouette.cache); JAXCOUETTE_CACHE_DIR=off disables it

    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            raise CLIError("missing command (figures, sweep, fit, simulate, compare, kinetic); see 'jaxcouette --help'")
        args.argv = argv
        with cache.guard():
            return args.func(args)
    except (CLIError, ValueError, PrecisionError) as e:
        msg = " ".join(str(e).split()) or type(e).__name__
        print(f"{PROG}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
