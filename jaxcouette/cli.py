r"""``jaxcouette`` command-line interface.

Subcommands::

    jaxcouette figures --out DIR [--no-dsmc]      # seed paper Figs. 1(a,b), 2(a,b): PNG + CSV + JSON
    jaxcouette sweep gas --alpha 0.5 --a-min 0.62 --a-max 2 --points 200 --out sweep.csv
    jaxcouette sweep impurity --alpha 0.5 --mass-ratio 2 --out imp.csv
    jaxcouette fit data.csv [--params alpha|z|alpha,alpha12] [--out estimates.json]  # + estimates_residuals.png
    jaxcouette simulate --alpha 0.5 --wall-speed 20 --length 8 --mass-ratio 2 --out run.json   # run B2
    jaxcouette simulate ... --checkpoint run.ckpt.npz --checkpoint-every-steps 2000   # restart file; the same
                                                           # command again resumes it
    jaxcouette simulate --alpha 1 --wall-speed 0 --wall-temperature-lower 1 --wall-temperature-upper 2 ...
    jaxcouette simulate ... --collisions hard_spheres      # inelastic hard spheres instead of the model
    jaxcouette compare --out DIR [--particles 10000] [--steps 8000]   # model vs hard spheres: CSV, JSON, PNG
    jaxcouette kinetic --alpha 0.5 --wall-speed 20 --length 8 --mass-ratio 2 --out b2   # deterministic solver
    jaxcouette system --alpha 0.5 --model viscosity --mass-ratio 2 --out s.json   # a System as JSON
    jaxcouette sweep impurity --system s.json       # ... and every physics subcommand takes --system FILE
    jaxcouette warmup                                               # compile the solve/fit programs once per machine
    jaxcouette distributions --out DIR [--particles 20000] [--no-hard-spheres] [--no-negative-gamma]
                                                          # DSMC velocity histograms vs the exact distribution

``sweep`` accepts a comma-separated list for one of the parameters (``--alpha 0.3,0.5,0.7`` or, for the
impurity, ``--mass-ratio``, ``--alpha12``, ``--size-ratio``): the CSV then has one row per (value, a).
``--system FILE`` (sweep, simulate, compare, figures, fit) reads a :class:`~jaxcouette.System` written by
``jaxcouette system`` (:meth:`System.to_dict`'s JSON) in place of the physics flags; a flag given as well
must equal the system's value (the one rule of :func:`jaxcouette.system.resolve`), else an error naming both.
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


def _load_system(path):
    """The :class:`~jaxcouette.System` of a ``--system`` file (``System.to_dict``'s JSON), or None."""
    if path is None:
        return None
    from .system import System

    path = pathlib.Path(path)
    if not path.exists():
        raise CLIError(f"--system: no such file: {path}")
    try:
        d = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise CLIError(f"--system {path}: not a JSON file ({e})")
    if not isinstance(d, dict):
        raise CLIError(f"--system {path}: expected a System's JSON object (jaxcouette system --out FILE)")
    return System.from_dict(d)


def _physics(args, where, names):
    """(system or None, {name: value}) of the physics flags ``names`` (dest names) of a subcommand and
    its ``--system`` file, by the one rule (:func:`jaxcouette.system.resolve`: a flag given beside the
    system must equal its value). Without a system: the flags as given (None: not given)."""
    from .system import resolve

    system = _load_system(getattr(args, "system_file", None))
    given = {}
    for n in names:
        v = getattr(args, n)
        if isinstance(v, list):  # sweep's comma lists: one value beside a system
            if system is not None and len(v) > 1:
                raise CLIError(f"--{n.replace('_', '-')} takes one value with --system (a system's tracers are "
                               "its species)")
            v = v[0] if system is not None else v
        given[n] = v
    if system is None:
        return None, given
    return system, resolve(system, f"{PROG} {where}", **given)


def _add_system_flag(parser):
    parser.add_argument("--system", dest="system_file", default=None, metavar="JSON",
                        help="the physical system (jaxcouette system --out FILE) in place of the physics flags; "
                             "a flag given as well must equal its value")

# -------------------------------------------------------------------------------- figures
def cmd_figures(args):
    from . import figures

    if args.points < 10:
        raise CLIError("--points must be >= 10")
    system = _load_system(args.system_file) or figures.SEED
    figures.make_figures(args.out, dsmc=not args.no_dsmc, particles=args.particles, steps=args.steps,
                         key=args.key, points=args.points, a_max=args.a_max,
                         cache=args.cache or figures.CACHE_FILE, progress=True, system=system,
                         kinetic=None if args.kinetic == "none" else args.kinetic)
    if args.save_cache:
        if args.no_dsmc:
            raise CLIError("--save-cache needs a DSMC run (drop --no-dsmc)")
        import csv

        with open(pathlib.Path(args.out) / "dsmc.csv") as f:
            pts = [{k: (float(v) if k not in ("particles", "steps", "key") else int(v))
                    for k, v in row.items()} for row in csv.DictReader(f)]
        figures.save_cache(pts, args.save_cache, dict(
            alpha=system.alpha, model=system.to_dict()["model"], system=system.to_dict(), particles=args.particles,
            steps=args.steps, key=args.key, runs=[list(r) for r in figures.DSMC_RUNS]))
        print(f"[figures] wrote the DSMC cache {args.save_cache}")
    return 0


# ---------------------------------------------------------------------------------- sweep
def cmd_sweep(args):
    imp = args.what == "impurity"
    names = ("alpha", "model") + (("mass_ratio", "alpha12", "size_ratio") if imp else ())
    if not imp:
        for name in ("mass_ratio", "alpha12"):
            if getattr(args, name) is not None:
                raise CLIError(f"--{name.replace('_', '-')} applies to 'sweep impurity' only")
    system, phys = _physics(args, "sweep", names)
    if args.points < 2:
        raise CLIError("--points must be >= 2")
    if system is not None:  # one combination per tracer species of the system (the gas: one)
        if imp and not system.tracers:
            raise CLIError("sweep impurity: the --system has no tracer species")
        scan = "mass_ratio" if imp and system.n_tracers > 1 else None
        systems = [system.select(j) for j in range(system.n_tracers)] if imp else [system.gas()]
        combos = [dict(alpha=s.alpha, **({} if not imp else dict(mass_ratio=s.mass_ratio, alpha12=s.alpha12,
                                                                  size_ratio=s.size_ratio))) for s in systems]
        model = system.model
    else:
        lists = {"alpha": phys["alpha"] or [0.5]}
        if imp:
            if phys["mass_ratio"] is None:
                raise CLIError("sweep impurity needs --mass-ratio (or --system)")
            lists.update(mass_ratio=phys["mass_ratio"], alpha12=phys["alpha12"] or [None],
                         size_ratio=phys["size_ratio"] or [1.0])
        multi = [k for k, v in lists.items() if len(v) > 1]
        if len(multi) > 1:
            raise CLIError(f"only one parameter may take several values, got {', '.join(multi)}")
        scan = multi[0] if multi else None
        combos = []
        for v in lists[scan] if scan else [None]:
            c = {k: vals[0] for k, vals in lists.items()}
            if scan:
                c[scan] = v
            combos.append(c)
        from .system import System

        model = phys["model"] or "gk"
        systems = [System.of(alpha=c["alpha"], model=model, **({} if not imp else dict(
            mass_ratio=c["mass_ratio"], alpha12=c["alpha12"], size_ratio=c["size_ratio"]))) for c in combos]

    from . import sweep

    out = pathlib.Path(args.out)
    if out.suffix.lower() != ".csv":
        out = out.with_suffix(".csv") if out.suffix else out / "sweep.csv"
    param_cols = list(combos[0])
    columns, info = {}, []
    t0 = time.perf_counter()
    for i, (c, sysc) in enumerate(zip(combos, systems)):
        a, cp = sweep.shear_grid(system=sysc, a_min=args.a_min, a_max=args.a_max, points=args.points,
                                 with_threshold=False)
        label = ", ".join(f"{k} = {v:g}" for k, v in c.items() if v is not None)
        print(f"[sweep {i + 1}/{len(combos)}] {args.what}: {label}; a_c = {float(cp.a_c):.6f}, "
              f"a_th = {float(cp.a_th):.6f}; {a.size} shear rates in [{a[0]:.6g}, {a[-1]:.6g}] ...", flush=True)
        t1 = time.perf_counter()
        block = {k: np.full_like(a, np.nan if c[k] is None else c[k]) for k in param_cols}
        block.update(sweep.gas_table(a, system=sysc))
        if imp:
            it = sweep.impurity_table(a, system=sysc)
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
    extra = {} if system is None else dict(physical_system=system.to_dict(), system_file=str(args.system_file))
    model_name = model if isinstance(model, str) else getattr(model, "name", str(model))
    csv, side = sweep.write_table(columns, out, system=args.what, model=model_name, points=args.points,
                                  scanned=scan, parameters=info, seconds=time.perf_counter() - t0,
                                  command=" ".join([PROG] + list(args.argv)), **extra)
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
    # the one rule between the flags and --system; the fit then takes from the system what it does not
    # fit (model, alpha or z, alpha12, the tracer's mass and size ratio: fit_restitution(system=...))
    system, _ = _physics(args, "fit", ("alpha", "z", "model", "mass_ratio", "size_ratio", "alpha12"))
    phys = {k: getattr(args, k) for k in ("alpha", "z", "model", "mass_ratio", "size_ratio", "alpha12")}
    fdata = {k: data[k] for k in FIT_COLUMNS if k in data}
    ignored = [k for k in data if k not in FIT_COLUMNS and k not in ("mass_ratio", "size_ratio")]
    for name in ("mass_ratio", "size_ratio"):  # scalars: flag, else a constant CSV column (else the system's)
        v = phys[name]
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
    if system is not None:
        kw["system"] = system
    for name in ("alpha", "alpha12", "z"):
        if phys[name] is not None:
            kw[name] = phys[name]
    model_name = _model_name(args.model or (system.model if system is not None else "gk"))
    print(f"[fit] {len(data['a'])} points from {args.data}, columns {', '.join(k for k in data if k not in ignored)}"
          + (f" (ignored: {', '.join(ignored)})" if ignored else "")
          + f"; fitting {', '.join(params)} ({model_name}) ...", flush=True)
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
        meta = dict(data=str(args.data), params=list(params), model=model_name,
                    mass_ratio=fdata.get("mass_ratio"), size_ratio=fdata.get("size_ratio"),
                    alpha=kw.get("alpha"), alpha12=kw.get("alpha12"), z=kw.get("z"), errors_in_a=args.errors_in_a,
                    result=est, **_versions())
        if system is not None:
            meta.update(system=system.to_dict(), system_file=str(args.system_file))
        out.write_text(json.dumps(meta, indent=2))
        png = plot_fit(res, fdata, out.with_name(out.stem + "_residuals.png"), title=pathlib.Path(args.data).name)
        print(f"wrote {out} and {png}")
    return 0


def _model_name(model):
    return model if isinstance(model, str) else getattr(model, "name", str(model))


def _checkpoint_every(text):
    """--checkpoint-every (older form): only 'N steps' or 'X s'; a plain number is refused (it
    meant seconds) naming the options that say the unit."""
    try:
        x = float(text)
    except ValueError:
        return text  # 'N steps' / 'X s', checked by dsmc.simulate (one error message)
    raise CLIError(f"--checkpoint-every {text} is ambiguous (a plain number used to mean SECONDS): give "
                   f"--checkpoint-every-seconds {x:g} or --checkpoint-every-steps {text}")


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
        res = dsmc.resume(args.resume, progress=True, checkpoint_every_steps=args.checkpoint_every_steps,
                          checkpoint_every_seconds=args.checkpoint_every_seconds, checkpoint_every=args.checkpoint_every)
        m = dsmc.measure(res)
        settings = dict(resumed_from=str(args.resume), scene=res.scene.to_dict(),
                        params=res.params.to_dict(), steps=res.steps)
    else:
        both_walls = args.wall_velocity_lower is not None and args.wall_velocity_upper is not None
        system, phys = _physics(args, "simulate", ("alpha", "model", "mass_ratio", "size_ratio", "alpha12"))
        if phys["alpha"] is None or (args.wall_speed is None and not both_walls):
            raise CLIError("simulate needs --alpha (or --system) and --wall-speed (or both --wall-velocity-lower "
                           "and --wall-velocity-upper; or --resume CHECKPOINT)")
        length = args.length
        if args.l_sim is not None:
            if length is not None:
                raise CLIError("give either --length or --l-sim (the same: simulation units), not both")
            length = args.l_sim
        if length is None:
            length = 8.0
        kind = "inelastic hard spheres" if args.collisions == "hard_spheres" else "kinetic model"
        walls = dict(wall_speed=args.wall_speed, wall_temperature=args.wall_temperature,
                     wall_temperature_lower=args.wall_temperature_lower,
                     wall_temperature_upper=args.wall_temperature_upper,
                     wall_velocity_lower=args.wall_velocity_lower, wall_velocity_upper=args.wall_velocity_upper)
        w = dsmc.wall_keywords(**walls)  # checked before anything runs (ValueError naming the option)
        uw = float(w["wall_velocity_upper"] - w["wall_velocity_lower"])
        wall_text = (f"U_w = {uw:g}" if float(w["wall_velocity_lower"]) == -uw / 2 else
                     f"walls at u_x = {float(w['wall_velocity_lower']):g}, {float(w['wall_velocity_upper']):g}")
        if float(w["wall_temperature_lower"]) != float(w["wall_temperature_upper"]):
            wall_text += (f", T_lower = {float(w['wall_temperature_lower']):g}, "
                          f"T_upper = {float(w['wall_temperature_upper']):g}")
        elif float(w["wall_temperature_lower"]) != 1.0:
            wall_text += f", T_w = {float(w['wall_temperature_lower']):g}"
        mu = phys["mass_ratio"]
        if system is None:
            phys.update(model=phys["model"] or "gk", size_ratio=1.0 if phys["size_ratio"] is None else phys["size_ratio"])
        print(f"[simulate] Couette DSMC ({kind}): alpha = {phys['alpha']:g}, {wall_text}, "
              f"length = {length:.4g} ({length / dsmc.MEAN_FREE_PATH:.4g} mean free paths), "
              f"{args.particles} particles, {args.steps} steps, {args.precision}"
              + ("" if mu is None else ", impurity mu = " + ", ".join(f"{v:g}" for v in np.atleast_1d(mu)))
              + " ...", flush=True)
        physics = dict(system=system) if system is not None else dict(
            alpha=phys["alpha"], mass_ratio=mu, size_ratio=phys["size_ratio"], alpha12=phys["alpha12"],
            model=phys["model"])
        m, res = dsmc.run_couette(length=length,
                                  particles=args.particles, steps=args.steps, key=args.key,
                                  **physics, precision=args.precision,
                                  checkpoint=args.checkpoint, checkpoint_every_steps=args.checkpoint_every_steps,
                                  checkpoint_every_seconds=args.checkpoint_every_seconds,
                                  checkpoint_every=args.checkpoint_every,
                                  progress=True, return_result=True, collisions=args.collisions, **walls)
        settings = dict(alpha=phys["alpha"], **walls, length=length,
                        mean_free_paths=length / dsmc.MEAN_FREE_PATH, particles=args.particles, steps=args.steps,
                        key=args.key, mass_ratio=mu, size_ratio=phys["size_ratio"],
                        alpha12=phys["alpha12"], model=_model_name(phys["model"]), precision=args.precision,
                        collisions=args.collisions, command=" ".join([PROG] + list(args.argv)))
        if system is not None:
            settings.update(system=system.to_dict(), system_file=str(args.system_file))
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
    system = _load_system(args.system_file)
    if system is None:
        what = f"alpha = alpha12 = {0.5 if args.alpha is None else args.alpha:g}, omega = 1, mu = 2, 0.5"
    else:
        what = f"the system of {args.system_file} (alpha = {system.alpha:g}, mu = " + ", ".join(
            f"{t.mass_ratio:g}" for t in system.tracers) + ")"
    print(f"[compare] hard spheres vs kinetic model: {what}; runs (U_w, L_sim) = {list(runs)}; "
          f"{args.particles} particles/species, {args.steps} steps ...", flush=True)
    r = compare_hard_spheres(out=args.out, alpha=args.alpha, runs=runs, particles=args.particles,
                             steps=args.steps, key=args.key, kinetic_model=not args.no_kinetic_model,
                             figures=not args.no_figures, progress=True, system=system)
    for name, s in r.summary.items():
        print(f"{name:26s} " + "  ".join(f"{k}: {v['mean_rel_diff'] * 100:.1f}%" for k, v in s.items()))
    for p in r.paths:
        print(f"wrote {p}")
    return 0


def cmd_distributions(args):
    from . import distribution_figures as D

    if min(args.steps, args.neg_steps, args.usf_steps) < 400:
        raise CLIError("--steps, --usf-steps and --neg-steps must be >= 400")
    paths = D.make_distributions(args.out, particles=args.particles, steps=args.steps, key=args.key,
                                 cells=args.cells, usf_particles=args.usf_particles, usf_steps=args.usf_steps,
                                 hard_spheres=not args.no_hard_spheres,
                                 hs_particles=args.hs_particles, negative_gamma=not args.no_negative_gamma,
                                 neg_particles=args.neg_particles, neg_steps=args.neg_steps,
                                 progress=True)
    for p in paths:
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
    args.mass_ratio = tuple(mu) if isinstance(mu, list) else mu  # species, not a sweep list
    system, phys = _physics(args, "kinetic", ("alpha", "model", "mass_ratio", "size_ratio", "alpha12"))
    if phys["alpha"] is None:
        raise CLIError("kinetic needs --alpha (or --system)")
    physics = dict(system=system) if system is not None else dict(
        alpha=phys["alpha"], mass_ratio=mu, size_ratio=phys["size_ratio"], alpha12=phys["alpha12"],
        model=phys["model"])
    mu = phys["mass_ratio"]
    print(f"[kinetic] alpha = {phys['alpha']:g} ({_model_name(phys['model'] or 'gk')}), U_w = {args.wall_speed}, length = {args.length}, "
          f"grid {disc.cells} cells x {disc.vx} v_x x {disc.vy} v_y" + (f", tracers mu = {mu}" if mu is not None else "")
          + " ...", flush=True)
    r = kinetic.solve_couette(**physics, wall_speed=one(args.wall_speed), length=one(args.length),
                              wall_temperature=one(args.wall_temperature),
                              wall_temperature_lower=one(args.wall_temperature_lower),
                              wall_temperature_upper=one(args.wall_temperature_upper),
                              wall_velocity_lower=one(args.wall_velocity_lower),
                              wall_velocity_upper=one(args.wall_velocity_upper), discretisation=disc,
                              error_estimate=not args.no_error_estimate, progress=True)
    print(r.table(theory=not args.no_theory))
    planes = args.distributions if args.distributions is not None else [0.0]
    for p in r.save(args.out, distributions=planes):
        print(f"wrote {p}")
    return 0


def cmd_system(args):
    """Write a System (``System.to_dict``'s JSON) for ``--system`` of the other subcommands."""
    from .system import System

    if (args.alpha is None) == (args.z is None):
        raise CLIError("system needs exactly one of --alpha (restitution in (0, 1]) or --z (= zeta/nu >= 0)")
    one = lambda v: None if v is None else (v[0] if len(v) == 1 else tuple(v))  # noqa: E731
    s = System.of(alpha=args.alpha, z=args.z, model=args.model, mass_ratio=one(args.mass_ratio),
                  size_ratio=one(args.size_ratio) if args.size_ratio is not None else 1.0,
                  alpha12=one(args.alpha12))
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(s.to_dict(), indent=2))
    tr = "; ".join(f"tracer mu = {t.mass_ratio:g}, omega = {t.size_ratio:g}, alpha12 = {t.alpha12:g}"
                   for t in s.tracers) or "no tracers"
    gas = f"alpha = {s.alpha:g}" if s.alpha is not None else f"z = {s.z:g}"
    print(f"[system] {gas}, model {_model_name(s.model)}, z = {s.z_value:.6g}; {tr}")
    print(f"wrote {out}")
    return 0


def cmd_warmup(args):
    from . import cache
    from .fit.warmup import warm_up
    from .programs import store_status

    st = cache.configure()
    if st["dir"] is None:
        raise CLIError(f"no compilation cache to fill ({st['source']}: {st['reason']}); unset JAXCOUETTE_CACHE_DIR=off")
    print(f"[warmup] filling {st['dir']} (compiled programs) and {store_status()['dir']} (traced programs) ...",
          flush=True)
    done = warm_up()
    print(f"[warmup] done: {len(done)} steps in {sum(t for _, t in done):.1f} s; a fresh process now loads "
          "these programs instead of tracing and compiling them")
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
    _add_system_flag(f)
    f.set_defaults(func=cmd_figures)

    s = sub.add_parser("sweep", help="theory over a grid of shear rates a",
                       description="Exact bulk theory (gas: gamma, rheology, heat flux; impurity: chi and its "
                                   "rheology) on a grid of reduced shear rates a, as CSV + JSON sidecar.")
    s.add_argument("what", choices=["gas", "impurity"], metavar="{gas,impurity}")
    s.add_argument("--alpha", type=_floats, default=None, help="restitution α (default 0.5; or a comma list)")
    s.add_argument("--mass-ratio", type=_floats, default=None, help="impurity μ = m1/m2 (or a list)")
    s.add_argument("--alpha12", type=_floats, default=None, help="impurity α12 (default α; or a list)")
    s.add_argument("--size-ratio", type=_floats, default=None, help="impurity ω = d1/d2 (default 1; or a list)")
    s.add_argument("--model", default=None, choices=["gk", "viscosity"],
                   help="collision-frequency preset (docs/theory.md §2; default gk)")
    _add_system_flag(s)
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
    t.add_argument("--model", default=None, choices=["gk", "viscosity"],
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
    _add_system_flag(t)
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
                   help="relative wall speed U_w in (k_B T_u/m2)^½ (T_u = 1): lower wall at -U_w/2, upper at +U_w/2")
    m.add_argument("--wall-temperature", type=float, default=1.0, help="temperature of both walls (default 1)")
    m.add_argument("--wall-temperature-lower", type=float, default=None,
                   help="temperature of the wall at y = -L/2 (default --wall-temperature)")
    m.add_argument("--wall-temperature-upper", type=float, default=None,
                   help="temperature of the wall at y = +L/2 (default --wall-temperature)")
    m.add_argument("--wall-velocity-lower", type=float, default=None,
                   help="x-velocity of the wall at y = -L/2 (default -U_w/2; with --wall-velocity-upper, "
                        "--wall-speed is optional and must equal upper - lower)")
    m.add_argument("--wall-velocity-upper", type=float, default=None,
                   help="x-velocity of the wall at y = +L/2 (default +U_w/2)")
    m.add_argument("--length", type=float, default=None,
                   help="plate separation L in simulation units, λ/√2 (λ the mean free path; default 8 = run B2, "
                        "5.66 mean free paths) — the length of dsmc.couette / dsmc.run_couette")
    m.add_argument("--l-sim", type=float, default=None, help="the same as --length (older name)")
    m.add_argument("--particles", type=_positive_int, default=20_000, help="gas particles (and per impurity)")
    m.add_argument("--steps", type=_positive_int, default=8000, help="steps (the first 3/8 are the transient)")
    m.add_argument("--mass-ratio", type=float, default=None,
                   help="impurity μ = m1/m2 (one tracer, scalar results; no impurity if omitted)")
    m.add_argument("--size-ratio", type=float, default=None, help="impurity ω = d1/d2 (default 1)")
    m.add_argument("--alpha12", type=float, default=None, help="impurity–gas restitution α12 (default α)")
    m.add_argument("--model", default=None, choices=["gk", "viscosity"], help="collision-frequency preset (default gk)")
    _add_system_flag(m)
    m.add_argument("--key", type=int, default=0, help="random seed (same seed, same bits)")
    m.add_argument("--precision", default="float64", choices=["float64", "float32"],
                   help="particle state precision (cell sums stay float64)")
    m.add_argument("--checkpoint", default=None, metavar="NPZ",
                   help="write a restart file during the run; the same command again resumes it")
    m.add_argument("--checkpoint-every-steps", type=_positive_int, default=None, metavar="N",
                   help="write the restart file every N steps (at the next chunk boundary)")
    m.add_argument("--checkpoint-every-seconds", type=float, default=None, metavar="S",
                   help="write the restart file every S seconds of wall time (with --checkpoint-every-steps: "
                        "whichever comes first; with neither: every 300 s)")
    m.add_argument("--checkpoint-every", default=None, type=_checkpoint_every, metavar="'N steps'|'S s'",
                   help="older form of the two above: only with its unit ('2000 steps', '300 s')")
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
    c.add_argument("--alpha", type=float, default=None, help="alpha = alpha12 (default: the seed's 0.5)")
    c.add_argument("--wall-speeds", type=_floats, default=None, help="U_w list (default 7,12,20,30,45)")
    c.add_argument("--l-sim", type=_floats, default=None,
                   help="plate separations L in simulation units (λ/√2), a list or one value")
    c.add_argument("--particles", type=_positive_int, default=10_000, help="particles per species")
    c.add_argument("--steps", type=_positive_int, default=8000, help="time steps per run")
    c.add_argument("--key", type=int, default=0, help="random seed")
    c.add_argument("--no-kinetic-model", action="store_true", help="skip the kinetic-model DSMC")
    c.add_argument("--no-figures", action="store_true", help="write CSV and JSON only")
    _add_system_flag(c)
    c.set_defaults(func=cmd_compare)

    d = sub.add_parser("distributions", help="velocity distributions: DSMC histograms vs the exact distribution",
                       description="Velocity histograms of DSMC runs against the exact distribution of the bulk "
                                   "solution at the measured a (alpha = alpha12 = 0.5): the kinetic model's gas and "
                                   "tracers (mu = 2, 0.5) at run B2 and in the uniform shear flow at a_th (c_x, c_y "
                                   "marginals with pulls, the joint (c_x, c_y) density), inelastic hard spheres against the model's distribution, and "
                                   "the gamma < 0 branch in channels of increasing width against the c^-3 tail. PNG + "
                                   "CSV + JSON in --out.")
    d.add_argument("--out", required=True, help="output directory")
    d.add_argument("--particles", type=_positive_int, default=20_000, help="particles per species (kinetic model)")
    d.add_argument("--steps", type=_positive_int, default=10_000, help="steps of the B2 runs (3/8 transient)")
    d.add_argument("--cells", type=_positive_int, default=50, help="cells of the B2 runs (5 per unit length below)")
    d.add_argument("--key", type=int, default=0, help="random seed")
    d.add_argument("--usf-particles", type=_positive_int, default=10_000,
                   help="particles per species of the uniform-shear-flow run")
    d.add_argument("--usf-steps", type=_positive_int, default=16_000, help="steps of the uniform-shear-flow run")
    d.add_argument("--hs-particles", type=_positive_int, default=10_000,
                   help="hard-sphere particles per species")
    d.add_argument("--neg-particles", type=_positive_int, default=10_000, help="gas particles of the gamma < 0 channels")
    d.add_argument("--neg-steps", type=_positive_int, default=20_000, help="steps of the gamma < 0 channels")
    d.add_argument("--no-hard-spheres", action="store_true", help="skip the hard-sphere run")
    d.add_argument("--no-negative-gamma", action="store_true", help="skip the gamma < 0 channels")
    d.set_defaults(func=cmd_distributions)

    k = sub.add_parser("kinetic", help="deterministic kinetic solution of the whole channel (no noise)",
                       description="The kinetic model the DSMC simulates, solved deterministically in the whole "
                                   "channel between diffuse walls (Knudsen layers included): prints the bulk "
                                   "fields (the DSMC's reduction) with their discretisation-error estimates beside "
                                   "the bulk theory at the measured a, and writes <out>.json (everything + settings "
                                   "+ versions), <out>_bulk.csv, <out>_profiles.csv and <out>_distribution_y<y>.csv.")
    k.add_argument("--alpha", type=float, default=None, help="gas restitution α in (0, 1] (or --system)")
    k.add_argument("--wall-speed", type=_floats, default=None,
                   help="relative wall speed U_w (walls at -U_w/2, +U_w/2); a comma list: one channel each")
    k.add_argument("--length", type=_floats, default=[8.0], help="plate separation L in λ/√2 (default 8 = run B2)")
    k.add_argument("--wall-temperature", type=_floats, default=[1.0], help="both walls' temperature (default 1)")
    k.add_argument("--wall-temperature-lower", type=_floats, default=None, help="lower wall's temperature")
    k.add_argument("--wall-temperature-upper", type=_floats, default=None, help="upper wall's temperature")
    k.add_argument("--wall-velocity-lower", type=_floats, default=None, help="lower wall's x-velocity")
    k.add_argument("--wall-velocity-upper", type=_floats, default=None, help="upper wall's x-velocity")
    k.add_argument("--mass-ratio", type=_floats, default=None, help="tracer μ (a comma list: several species)")
    k.add_argument("--size-ratio", type=float, default=None, help="tracer ω = d1/d2 (default 1)")
    k.add_argument("--alpha12", type=float, default=None, help="tracer–gas restitution α12 (default α)")
    k.add_argument("--model", default=None, choices=["gk", "viscosity"], help="collision-frequency preset (default gk)")
    _add_system_flag(k)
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

    y = sub.add_parser("system", help="write a physical system as JSON (for --system FILE)",
                       description="The physical system (gas alpha or z, model; tracer species mu, omega, alpha12) "
                                   "as System.to_dict's JSON, for --system FILE of sweep, simulate, compare, "
                                   "figures and fit.")
    y.add_argument("--alpha", type=float, default=None, help="gas restitution α in (0, 1]")
    y.add_argument("--z", type=float, default=None, help="z = ζ/ν >= 0 instead of α (gas only)")
    y.add_argument("--model", default="gk", choices=["gk", "viscosity"], help="collision-frequency preset")
    y.add_argument("--mass-ratio", type=_floats, default=None,
                   help="tracer μ = m1/m2: one number (one tracer, scalar results) or a comma list (species)")
    y.add_argument("--size-ratio", type=_floats, default=None, help="tracer ω = d1/d2 (one, or one per species)")
    y.add_argument("--alpha12", type=_floats, default=None, help="tracer α12 (default α; one, or one per species)")
    y.add_argument("--out", required=True, help="JSON path")
    y.set_defaults(func=cmd_system)

    w = sub.add_parser("warmup", help="compile the solve and fit programs once (fills the caches: later processes "
                                      "load them)")
    w.set_defaults(func=cmd_warmup)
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
            raise CLIError("missing command (figures, sweep, fit, simulate, compare, distributions, system, warmup); "
                           "see 'jaxcouette --help'")

            raise CLIError("missing command (figures, sweep, fit, simulate, compare, kinetic, system, warmup); see "
                           "'jaxcouette --help'")
        args.argv = argv
        with cache.guard():
            return args.func(args)
    except (CLIError, ValueError, PrecisionError) as e:
        msg = " ".join(str(e).split()) or type(e).__name__
        print(f"{PROG}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
