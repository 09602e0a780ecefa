"""Are the DSMC error bars right? Independent replicates against the reported errors, on a grid.

Per setting of :data:`SETTINGS` (issue 25: gk, α = α12 = 0.5, Δt = 0.01; few (20) and many (200)
particles per cell, with and without a μ = 2 tracer, one hard-sphere scene) one ensemble of
``--members`` (default 64) independent members with identical parameters, one compiled program,
sampled from step 1500 on in fine blocks of 25 steps. The first steps of a run do not depend on how
long it goes on (random numbers depend only on (key, step, species, event, row)), so windows of the
block sums *are* the shorter runs:

* ``short``: the schedule of ``jaxcouette figures`` (4000 steps, transient 3/8 = 1500): window
  [1500, 4000), 100 blocks of 25 steps;
* ``steady_short``: the same 2500 sampled steps later ([8000, 10500), the first setting only);
* ``long``: the rest of the run after a long transient ([4000, 10000) in 120 blocks of 50 steps;
  [8000, 20000) in 96 blocks of 125 steps for the first setting).

For each window and each of a, γ, χ, η*, N1: the scatter of the E member values (standard
deviation, ddof = 1: the assumption-free ensemble error) over the rms reported error — the
correlation-aware error of dsmc.measure (jaxcouette.dsmc.errors) and the old 10-block jackknife
(the same window in 10 blocks, (B−1)/B Σ(θ_(b) − θ̄)²) — with the ratio's own uncertainty
ratio/√(2(E−1)) (±9 % at 64 members), the mean N_eff, the share of members whose field was flagged
too short and of members whose run warns at all (any field flagged: the ShortRunWarning a single
run of that length gives), and the drift of the ensemble mean between the window's halves (a
stationarity check, in units of its error). Right errors give ratios near 1; issue 25 asks for
[0.8, 1.25].

    nice -n 10 python benchmarks/dsmc_error_bars.py --simulate bgk_tracer_20   # one setting (64 members)
    python benchmarks/dsmc_error_bars.py --analyse                           # every simulated setting
    nice -n 10 python benchmarks/dsmc_error_bars.py --fit                    # fit_restitution: new vs old errors

Writes benchmarks/results/dsmc_error_bars_grid.csv and .json (settings, versions, machine); the
block sums of each setting are kept in ``--cache-dir`` (default out/errbars/<setting>.npz).
"""
import argparse
import csv
import dataclasses
import json
import os
import time
import warnings

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

from jaxcouette import dsmc  # noqa: E402
from jaxcouette.dsmc import errors as E  # noqa: E402
from jaxcouette.dsmc import load_result  # noqa: E402
from jaxcouette.metadata import jsonable, machine_line, run_metadata  # noqa: E402

FIELDS = ("a", "gamma", "chi", "eta", "N1")
HERE = os.path.dirname(os.path.abspath(__file__))

#: The grid of issue 25 (gk, α = α12 = 0.5, Δt = 0.01, blocks of 25 steps from step 1500 on; one
#: ensemble of ``--members`` identical members per setting): few (20) and many (200) particles per
#: cell, with and without tracers (μ = 2), one hard-sphere scene; every setting analysed over a
#: short window (the schedule of ``jaxcouette figures``: 2500 sampled steps after 1500) and a long one.
SETTINGS = {
    "bgk_tracer_20": dict(collisions="bgk", wall_speed=14.0, length=8.0, particles=1000, cells=50,
                          mass_ratio=2.0, steps=20_000,
                          windows=(("short", 1500, 4000, 1), ("steady_short", 8000, 10_500, 1),
                                   ("long", 8000, 20_000, 5))),
    "bgk_tracer_200": dict(collisions="bgk", wall_speed=14.0, length=8.0, particles=4000, cells=20,
                           mass_ratio=2.0, steps=10_000,
                           windows=(("short", 1500, 4000, 1), ("long", 4000, 10_000, 2))),
    "bgk_gas_40": dict(collisions="bgk", wall_speed=20.0, length=8.0, particles=2000, cells=50,
                       mass_ratio=None, steps=10_000,
                       windows=(("short", 1500, 4000, 1), ("long", 4000, 10_000, 2))),
    "hs_tracer_20": dict(collisions="hard_spheres", wall_speed=14.0, length=8.0, particles=1000, cells=50,
                         mass_ratio=2.0, steps=10_000,
                         windows=(("short", 1500, 4000, 1), ("long", 4000, 10_000, 2))),
    # the slow test's state (tests/test_dsmc_errors.py): a narrow channel (2.8 mean free paths), whose
    # slow modes decorrelate in ~50 steps, so that 5000 steps are a long run
    "bgk_tracer_20_L4": dict(collisions="bgk", wall_speed=7.0, length=4.0, particles=500, cells=25,
                             mass_ratio=2.0, steps=6500,
                             windows=(("short", 1500, 2500, 1), ("long", 1500, 6500, 1))),
}


def simulate_setting(name, members, key, cache, block_steps=25, transient=1500):
    """One ensemble of ``members`` identical members of setting ``name`` (one compiled program),
    sampled in blocks of ``block_steps`` steps from ``transient`` on; saved to ``cache``."""
    st = SETTINGS[name]
    extra = {} if st["mass_ratio"] is None else dict(mass_ratio=st["mass_ratio"])
    scene, params = dsmc.couette(alpha=0.5, wall_speed=[st["wall_speed"]] * members, length=st["length"],
                                 particles=st["particles"], cells=st["cells"], dt=0.01,
                                 collisions=st["collisions"], **extra)
    blocks = (st["steps"] - transient) // block_steps
    t = time.time()
    res = dsmc.simulate(scene, params, key=key, steps=st["steps"], transient=transient, blocks=blocks,
                        progress=True)
    wall = time.time() - t
    os.makedirs(os.path.dirname(os.path.abspath(cache)), exist_ok=True)
    res.save(cache)
    return res, wall


def window_result(res, start, end, merge):
    """The run restricted to sampled steps [start, end), fine blocks merged ``merge`` at a time."""
    bs = res.samples_per_block * res.scene.sample_every
    b0, b1 = (start - res.transient) // bs, (end - res.transient) // bs
    if (start - res.transient) % bs or (end - res.transient) % bs or (b1 - b0) % merge:
        raise ValueError(f"window [{start}, {end}) does not fall on blocks of {bs} steps merged {merge}")
    sums = {}
    for k, v in res.sums.items():
        w = v[:, b0:b1]
        sums[k] = w.reshape(w.shape[0], (b1 - b0) // merge, merge, *w.shape[2:]).sum(2)
    return dataclasses.replace(res, sums=sums, samples_per_block=res.samples_per_block * merge,
                               steps=end, transient=start)


def first(x):
    x = np.asarray(x, dtype=float)
    if x.ndim == 2 and x.shape[1] == 0:  # no tracer: NaN
        return np.full(x.shape[0], np.nan)
    return x[:, 0] if x.ndim == 2 else x


def old_jackknife(m):
    """The old error: delete-one-block jackknife treating the blocks as independent."""
    out = {}
    for k in FIELDS:
        rep = np.asarray(m.replicates[k], dtype=float)
        if rep.ndim == 3 and rep.shape[2] == 0:  # no tracer
            continue
        rep = rep[..., 0] if rep.ndim == 3 else rep  # (E, B): the first impurity species
        if not np.all(np.isfinite(rep)):
            continue
        B = rep.shape[1]
        out[k] = np.sqrt((B - 1) / B * np.sum((rep - rep.mean(1, keepdims=True)) ** 2, axis=1))
    return out


def quiet_measure(r):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always", E.ShortRunWarning)
        m = dsmc.measure(r)
    return m, [str(x.message) for x in w if issubclass(x.category, E.ShortRunWarning)]


COVARIANCES = (("a", "gamma", "cov_a_gamma"), ("a", "chi", "cov_a_chi"), ("gamma", "chi", "cov_gamma_chi"))


def covariance_rows(name, m):
    """The reported covariances (mean over members) against the members' sample covariance, and
    the correlation coefficients (reported: mean of cov/(σ_x σ_y); members: np.corrcoef)."""
    out = []
    for x, y, f in COVARIANCES:
        if not np.all(np.isfinite(first(getattr(m, y)))) or not np.all(np.isfinite(first(getattr(m, f)))):
            continue
        vx, vy = first(getattr(m, x)), first(getattr(m, y))
        c = first(getattr(m, f))
        r = c / (first(getattr(m, x + "_err")) * first(getattr(m, y + "_err")))
        out.append(dict(window=name, pair=f"{x}-{y}", reported_cov=float(np.mean(c)),
                        ensemble_cov=float(np.cov(vx, vy)[0, 1]), reported_corr=float(np.mean(r)),
                        ensemble_corr=float(np.corrcoef(vx, vy)[0, 1]),
                        ensemble_corr_unc=float((1 - np.corrcoef(vx, vy)[0, 1] ** 2) / np.sqrt(len(vx) - 1))))
    return out


def analyse(res, windows, setting=""):
    rows, notes, covs = [], {}, []
    bs = res.samples_per_block * res.scene.sample_every
    for name, start, end, merge in windows:
        sub = window_result(res, start, end, merge)
        m, warned = quiet_measure(sub)
        notes[name] = warned
        covs += covariance_rows(name, m)
        m10, _ = quiet_measure(window_result(res, start, end, (end - start) // (10 * bs)))
        old = old_jackknife(m10)
        mid = start + (end - start) // 2 // (merge * bs) * (merge * bs)
        h1, _ = quiet_measure(window_result(res, start, mid, merge))
        h2, _ = quiet_measure(window_result(res, mid, end, merge))
        Em = len(first(m.a))
        fields = [k for k in FIELDS if np.all(np.isfinite(first(getattr(m, k))))]
        shorts, wolff = {}, {}
        for k in fields:
            z = E.pseudo_values(np.asarray(getattr(m, k), float), m.replicates[k], axis=1)
            z = z[..., 0] if z.ndim == 3 else z
            shorts[k] = np.array([E.autocorrelation_error(z[i]).too_short for i in range(Em)])
            # the rule until issue 25: Wolff's window, S = 3
            wolff[k] = np.array([E.autocorrelation_error(z[i], S=E.WINDOW_S).error for i in range(Em)])
        run_warned = np.any(np.stack(list(shorts.values())), axis=0)
        for k in fields:
            v, e = first(getattr(m, k)), first(getattr(m, k + "_err"))
            scatter = float(np.std(v, ddof=1))
            rms_new, rms_old = float(np.sqrt(np.mean(e ** 2))), float(np.sqrt(np.mean(old[k] ** 2)))
            d = first(getattr(h2, k)) - first(getattr(h1, k))
            rows.append(dict(
                setting=setting, window=name, start=start, end=end, blocks=sub.blocks,
                block_steps=sub.samples_per_block * res.scene.sample_every, field=k, members=Em,
                mean=float(np.mean(v)), scatter=scatter, rms_err=rms_new, ratio=scatter / rms_new,
                ratio_unc=scatter / rms_new / np.sqrt(2 * (Em - 1)), rms_err_old=rms_old, ratio_old=scatter / rms_old,
                ratio_wolff=scatter / float(np.sqrt(np.mean(wolff[k] ** 2))),
                neff=float(np.mean(first(getattr(m, k + "_neff")))), too_short=float(np.mean(shorts[k])),
                run_warned=float(np.mean(run_warned)), ens_err=float(first(getattr(m, k + "_ens_err"))[0]),
                half_drift=float(np.mean(d)), half_drift_sigma=float(np.mean(d) / (np.std(d, ddof=1) / np.sqrt(Em)))))
    return rows, notes, covs


def old_jackknife_cov(m, x, y):
    """The old jackknife covariance (B−1)/B Σ (x_(b) − x̄)(y_(b) − ȳ) (first impurity species)."""
    rx, ry = (np.asarray(m.replicates[k], dtype=float) for k in (x, y))
    rx, ry = (r[..., 0] if r.ndim == 3 else r for r in (rx, ry))
    B = rx.shape[1]
    return (B - 1) / B * np.sum((rx - rx.mean(1, keepdims=True)) * (ry - ry.mean(1, keepdims=True)), axis=1)


def fit_side_by_side(args):
    """examples/fit_restitution.py's DSMC (six wall speeds, 10⁴ particles, 5000 steps, seed 0; 60
    blocks here so that the old 10-block jackknife reads the same data) fitted twice: with the new
    errors and covariances, and with the old 10-block jackknife ones."""
    from jaxcouette.fit import FitData, fit_restitution

    speeds = [7.0, 10.0, 13.0, 16.0, 20.0, 24.0]
    t = time.time()
    m, res = dsmc.run_couette(alpha=0.5, wall_speed=speeds, length=10 / 2**0.5, particles=10_000, steps=5000,
                              mass_ratio=2.0, key=0, blocks=60, progress=True, return_result=True)
    wall = time.time() - t
    m10, _ = quiet_measure(dataclasses.replace(res, sums={k: v.reshape(v.shape[0], 10, 6, *v.shape[2:]).sum(2)
                                                          for k, v in res.sums.items()},
                                               samples_per_block=res.samples_per_block * 6))
    new_rows = m.rows()
    old = old_jackknife(m10)
    old_rows = []
    for i, r in enumerate(new_rows):
        r = dict(r)
        for k in ("a", "gamma", "chi"):
            r[k + "_err"] = float(old[k][i])
        for x, y, f in COVARIANCES:
            r[f] = float(old_jackknife_cov(m10, x, y)[i])
        old_rows.append(r)
    out = {}
    for label, rows in (("new", new_rows), ("old", old_rows)):
        data = FitData.from_measurements(rows)
        gas = FitData.from_measurements(rows, observables=("gamma",))
        for name, d, p in (("gamma -> z", gas, ("z",)), ("gamma + chi -> alpha, alpha12", data, ("alpha", "alpha12"))):
            f = fit_restitution(d, params=p)
            out[f"{label}: {name}"] = dict(params=f.params, stderr=f.stderr, chi2=f.loss, dof=f.dof, p_value=f.p_value,
                                           converged=f.converged, notes=f.notes, pulls=f.pulls)
            print(f"{label:>3} errors, {name}: " + ", ".join(f"{k} = {f.params[k]:.4f} ± {f.stderr[k]:.4f}"
                                                           for k in f.names)
                  + f"; chi2 = {f.loss:.2f} / {f.dof} (p = {f.p_value:.3g}), converged {f.converged}")
    meta = run_metadata(speeds=speeds, length=10 / 2**0.5, particles=10_000, steps=5000, mass_ratio=2.0, alpha=0.5,
                        key=0, blocks=60, old_blocks=10, simulation_seconds=wall, machine=machine_line())
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "dsmc_error_bars_fit.json"), "w") as f:
        json.dump(jsonable(dict(meta, fits=out, rows_new=new_rows, rows_old=old_rows)), f, indent=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--simulate", choices=list(SETTINGS), default=None, help="simulate one setting")
    ap.add_argument("--members", type=int, default=64)
    ap.add_argument("--key", type=int, default=None, help="default: 25 + the setting's index")
    ap.add_argument("--cache-dir", default=os.path.join("out", "errbars"))
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    ap.add_argument("--analyse", action="store_true", help="analyse every simulated setting of --cache-dir")
    ap.add_argument("--fit", action="store_true",
                    help="instead: examples/fit_restitution.py's fits with the new and with the old errors")
    args = ap.parse_args()
    if args.fit:
        return fit_side_by_side(args)
    if args.simulate:
        key = 25 + list(SETTINGS).index(args.simulate) if args.key is None else args.key
        t = time.time()
        res, wall = simulate_setting(args.simulate, args.members, key, os.path.join(args.cache_dir, f"{args.simulate}.npz"))
        with open(os.path.join(args.cache_dir, f"{args.simulate}.json"), "w") as f:
            json.dump(dict(setting=args.simulate, members=args.members, key=key, wall=wall, machine=machine_line(),
                           load=os.getloadavg()), f)
        print(f"{args.simulate}: {wall:.0f} s; {machine_line()}; load {os.getloadavg()[0]:.1f}")
    if not args.analyse:
        return
    rows, notes, covs, info = [], {}, [], {}
    t = time.time()
    for name, st in SETTINGS.items():
        path = os.path.join(args.cache_dir, f"{name}.npz")
        if not os.path.exists(path):
            continue
        res = load_result(path)
        side = os.path.join(args.cache_dir, f"{name}.json")
        info[name] = dict({k: v for k, v in st.items() if k != "windows"},
                          **(json.load(open(side)) if os.path.exists(side) else {}))
        r, n, c = analyse(res, st["windows"], name)
        rows += r
        notes[name] = n
        covs += [dict(c_, setting=name) for c_ in c]
    t_an = time.time() - t
    os.makedirs(args.out, exist_ok=True)
    stem = os.path.join(args.out, "dsmc_error_bars_grid")
    with open(stem + ".csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    meta = run_metadata(settings=info, alpha=0.5, alpha12=0.5, model="gk", dt=0.01, transient=1500, block_steps=25,
                        analysis_seconds=t_an, machine=machine_line(), window_s=E.WINDOW_S, min_neff=E.MIN_NEFF,
                        short_run_warnings=notes)
    with open(stem + ".json", "w") as f:
        json.dump(jsonable(dict(meta, rows=rows, covariances=covs)), f, indent=1)
    print(f"{machine_line()}; analysis {t_an:.0f} s")
    print("| setting | window | blocks | field | scatter / rms error | Wolff S = 3 (before) | old 10-block jackknife | "
          "N_eff | field flagged | run warns | half drift (σ) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['setting']} | {r['window']} | {r['blocks']}×{r['block_steps']} | {r['field']} | {r['ratio']:.2f} ± "
              f"{r['ratio_unc']:.2f} | {r['ratio_wolff']:.2f} | {r['ratio_old']:.2f} | {r['neff']:.0f} | "
              f"{100 * r['too_short']:.0f} % | {100 * r['run_warned']:.0f} % | {r['half_drift_sigma']:+.1f} |")
    print("\n| setting | window | pair | correlation: reported (mean) | members (± unc.) |")
    print("|---|---|---|---|---|")
    for c in covs:
        print(f"| {c['setting']} | {c['window']} | {c['pair']} | {c['reported_corr']:+.2f} | {c['ensemble_corr']:+.2f} ± "
              f"{c['ensemble_corr_unc']:.2f} |")


if __name__ == "__main__":
    main()
