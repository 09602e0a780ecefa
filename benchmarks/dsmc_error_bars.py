"""Are the DSMC error bars right? Independent replicates against the reported errors.

One ensemble of E independent members with identical parameters (Couette, gk, α = α12 = 0.5,
μ = 2, U_w = 14, L_sim = 8, Δt = 0.01, 100 cells — the state of issue 19's measurement), one
compiled program, sampled from step ``--transient`` on in fine blocks of ``--block-steps`` steps.
The first steps of a run do not depend on how long it goes on (random numbers depend only on
(key, step, species, event, row)), so windows of the block sums *are* the shorter runs:

* ``short``: the schedule of ``jaxcouette figures`` (4000 steps, transient 3/8 = 1500): window
  [1500, 4000);
* ``short_steady``: the same 2500 sampled steps after the transient of the long run: [8000, 10500);
* ``long``: the convergence study's schedule (20 000 steps, transient 2/5 = 8000): [8000, 20000),
  the fine blocks merged 5 by 5 (96 blocks of 125 steps).

For each window and each of a, γ, χ, η*, N1: the scatter of the E member values (standard
deviation, ddof = 1: the assumption-free ensemble error) over the rms reported error — the new
correlation-aware error (dsmc.measure, jaxcouette.dsmc.errors) and the old 10-block jackknife
(the same window in 10 blocks, (B−1)/B Σ(θ_(b) − θ̄)²) — with the ratio's own uncertainty
ratio/√(2(E−1)), the mean N_eff, the fraction of members whose error was flagged too short, and
the drift of the ensemble mean between the window's halves (a stationarity check, in units of
its error). Right errors give ratios near 1; the issue asks for [0.75, 1.33].

    nice -n 10 python benchmarks/dsmc_error_bars.py                 # 32 members, 2000 particles/species
    nice -n 10 python benchmarks/dsmc_error_bars.py --particles 4000 --steps 4000 --tag n4000 \
        --cache out/dsmc_error_bars_n4000.npz                       # issue 19's run: the short window only
    nice -n 10 python benchmarks/dsmc_error_bars.py --fit           # fit_restitution: new vs old errors
    python benchmarks/dsmc_error_bars.py --analyse                  # re-analyse the saved block sums

Writes benchmarks/results/dsmc_error_bars.csv and .json (settings, versions, machine); the block
sums are kept in ``--cache`` (default out/dsmc_error_bars.npz) for ``--analyse``.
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


def windows(args):
    """(name, first step, end step, merge) of the analysed windows (those the run covers)."""
    ws = [("short", args.transient, 4000, 1), ("short_steady", 8000, 10500, 1), ("long", 8000, 20_000, 5)]
    return [w for w in ws if w[2] <= args.steps]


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
    return x[:, 0] if x.ndim == 2 else x


def old_jackknife(m):
    """The old error: delete-one-block jackknife treating the blocks as independent."""
    out = {}
    for k in FIELDS:
        rep = np.asarray(m.replicates[k], dtype=float)
        rep = rep[..., 0] if rep.ndim == 3 else rep  # (E, B): the first impurity species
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
        vx, vy = first(getattr(m, x)), first(getattr(m, y))
        c = first(getattr(m, f))
        r = c / (first(getattr(m, x + "_err")) * first(getattr(m, y + "_err")))
        out.append(dict(window=name, pair=f"{x}-{y}", reported_cov=float(np.mean(c)),
                        ensemble_cov=float(np.cov(vx, vy)[0, 1]), reported_corr=float(np.mean(r)),
                        ensemble_corr=float(np.corrcoef(vx, vy)[0, 1]),
                        ensemble_corr_unc=float((1 - np.corrcoef(vx, vy)[0, 1] ** 2) / np.sqrt(len(vx) - 1))))
    return out


def analyse(res, args):
    rows, notes, covs = [], {}, []
    bs = res.samples_per_block * res.scene.sample_every
    for name, start, end, merge in windows(args):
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
        for k in FIELDS:
            v, e = first(getattr(m, k)), first(getattr(m, k + "_err"))
            scatter = float(np.std(v, ddof=1))
            rms_new, rms_old = float(np.sqrt(np.mean(e ** 2))), float(np.sqrt(np.mean(old[k] ** 2)))
            d = first(getattr(h2, k)) - first(getattr(h1, k))
            z = E.pseudo_values(np.asarray(getattr(m, k), float), m.replicates[k], axis=1)
            short = np.array([E.autocorrelation_error(z[i]).too_short for i in range(Em)])
            rows.append(dict(
                window=name, start=start, end=end, blocks=sub.blocks, block_steps=sub.samples_per_block * 5,
                field=k, members=Em, mean=float(np.mean(v)), scatter=scatter,
                rms_err=rms_new, ratio=scatter / rms_new, ratio_unc=scatter / rms_new / np.sqrt(2 * (Em - 1)),
                rms_err_old=rms_old, ratio_old=scatter / rms_old, neff=float(np.mean(first(getattr(m, k + "_neff")))),
                too_short=float(np.mean(first(short))), ens_err=float(first(getattr(m, k + "_ens_err"))[0]),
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
    ap.add_argument("--members", type=int, default=32)
    ap.add_argument("--particles", type=int, default=2000, help="particles per species")
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--transient", type=int, default=1500)
    ap.add_argument("--block-steps", type=int, default=25)
    ap.add_argument("--key", type=int, default=19)
    ap.add_argument("--cache", default=os.path.join("out", "dsmc_error_bars.npz"))
    ap.add_argument("--out", default=os.path.join(HERE, "results"))
    ap.add_argument("--analyse", action="store_true", help="only re-analyse the cached block sums")
    ap.add_argument("--tag", default="", help="suffix of the result files (dsmc_error_bars_TAG.csv)")
    ap.add_argument("--fit", action="store_true",
                    help="instead: examples/fit_restitution.py's fits with the new and with the old errors")
    args = ap.parse_args()
    if args.fit:
        return fit_side_by_side(args)
    settings = dict(alpha=0.5, alpha12=0.5, mass_ratio=2.0, wall_speed=14.0, length=8.0, dt=0.01, cells=100,
                    model="gk", members=args.members, particles=args.particles, steps=args.steps,
                    transient=args.transient, block_steps=args.block_steps, key=args.key)
    if args.analyse:
        res = dsmc.load_result(args.cache)
        wall = res.wall_time
    else:
        scene, params = dsmc.couette(alpha=0.5, wall_speed=[14.0] * args.members, length=8.0,
                                     particles=args.particles, mass_ratio=2.0, cells=100, dt=0.01)
        blocks = (args.steps - args.transient) // args.block_steps
        t = time.time()
        res = dsmc.simulate(scene, params, key=args.key, steps=args.steps, transient=args.transient,
                            blocks=blocks, progress=True)
        wall = time.time() - t
        os.makedirs(os.path.dirname(os.path.abspath(args.cache)), exist_ok=True)
        res.save(args.cache)
    assert res.transient == args.transient and res.samples_per_block * 5 == args.block_steps
    t = time.time()
    rows, notes, covs = analyse(res, args)
    t_an = time.time() - t
    os.makedirs(args.out, exist_ok=True)
    stem = os.path.join(args.out, "dsmc_error_bars" + (f"_{args.tag}" if args.tag else ""))
    with open(stem + ".csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    meta = run_metadata(**settings, simulation_seconds=wall, analysis_seconds=t_an, machine=machine_line(),
                        windows=[dict(zip(("name", "start", "end", "merge"), x)) for x in windows(args)],
                        window_s=E.WINDOW_S, min_neff=E.MIN_NEFF, short_run_warnings=notes)
    with open(stem + ".json", "w") as f:
        json.dump(jsonable(dict(meta, rows=rows, covariances=covs)), f, indent=1)
    print(f"{machine_line()}; simulation {wall:.0f} s, analysis {t_an:.0f} s")
    print("| window | blocks | field | scatter / rms error (new) | old 10-block jackknife | N_eff | flagged | "
          "half drift (σ) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['window']} | {r['blocks']}×{r['block_steps']} | {r['field']} | {r['ratio']:.2f} ± "
              f"{r['ratio_unc']:.2f} | {r['ratio_old']:.2f} | {r['neff']:.0f} | {100 * r['too_short']:.0f} % | "
              f"{r['half_drift_sigma']:+.1f} |")
    print("\n| window | pair | correlation: reported (mean) | members (± unc.) | covariance: reported | members |")
    print("|---|---|---|---|---|---|")
    for c in covs:
        print(f"| {c['window']} | {c['pair']} | {c['reported_corr']:+.2f} | {c['ensemble_corr']:+.2f} ± "
              f"{c['ensemble_corr_unc']:.2f} | {c['reported_cov']:.3g} | {c['ensemble_cov']:.3g} |")


if __name__ == "__main__":
    main()
