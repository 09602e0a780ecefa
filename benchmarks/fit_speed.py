"""Speed of the restitution fit (issue 17): jaxcouette against a SciPy fit of the same data.

Data: 12 points of γ(a) and χ(a) (a = 0.9 … 2.0, α = 0.6, α12 = 0.8, μ = 2.5, "gk"), Gaussian noise
of 0.5 % in γ and 0.005 in χ (errors known, no covariances), fixed seed; ``a_err`` (1 %) only in the
"with a_err" row. The fit is ``fit_restitution(data, params=("alpha", "alpha12"), intervals=False)``.

Rows (seconds; the machine is named on top; other processes on a shared machine add noise, so
compare the columns of one run, printed side by side):

* steady fit in this process (median of ``--repeats``), the same with the profile intervals
  (the default) and with ``a_err`` (errors-in-variables profile likelihood);
* ``fit_restitution_batch`` of ``--batch`` data sets (noise redrawn): first call and second call,
  per data set;
* the first fit in a fresh process with a warm persistent compilation cache (a private cache
  directory, filled by one process before the timed one), and the bare ``import jaxcouette``;
* ``jaxcouette fit data.csv`` (10 points of γ with errors, ``--params alpha``) in a fresh process,
  warm cache;
* the SciPy fit: ``scipy.optimize.least_squares`` on the residuals of
  ``gamma_sp`` / ``chi_sp`` of tests/references/reference.py (``quad`` +
  ``brentq``: what one writes without jaxcouette), same data, its errors from (JᵀJ)⁻¹ at the
  optimum; estimates and errors of both are printed and must agree.

    python benchmarks/fit_speed.py                   # the table (a few minutes on 2 cores)
    python benchmarks/fit_speed.py --batch 64 --tag before --out benchmarks/results

Writes ``fit_speed[_TAG].csv`` with a JSON sidecar (settings, versions, machine).
"""
from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import common
import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jaxcouette as jc  # noqa: E402
from jaxcouette.fit import FitData, fit_restitution, fit_restitution_batch  # noqa: E402

ALPHA, ALPHA12, MU = 0.6, 0.8, 2.5
A = np.linspace(0.9, 2.0, 12)
PARAMS = ("alpha", "alpha12")


def truth(a=A):
    s = jc.solve_impurity(a, alpha=ALPHA, alpha12=ALPHA12, mass_ratio=MU)
    return np.asarray(s.gas.gamma), np.asarray(s.chi)


def dataset(seed, a_err=False, n_sets=None):
    g, c = truth()
    rng = np.random.default_rng(seed)
    shape = (A.size,) if n_sets is None else (n_sets, A.size)
    sg, sc, sa = 0.005 * g, np.full(A.size, 0.005), 0.01 * A
    full = lambda v: np.broadcast_to(v, shape).copy()  # noqa: E731
    a_obs = A * (1 + 0.01 * rng.standard_normal(shape)) if a_err else full(A)
    return FitData(a=a_obs, gamma=g + sg * rng.standard_normal(shape), gamma_err=full(sg),
                   chi=c + sc * rng.standard_normal(shape), chi_err=full(sc), mass_ratio=MU,
                   a_err=full(sa) if a_err else None)


def median_time(fn, repeats):
    ts, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def scipy_fit(d):
    """least_squares on quad + brentq residuals (the same whitened residuals, a exact)."""
    from scipy.optimize import least_squares

    from reference import chi_sp, critical_sp, gamma_sp  # tests/references (on the path through common)

    def resid(p):
        al, a12 = p
        z = 0.5 * (1 - al)  # gk: z = (1 − α)/2
        gc, _ = critical_sp(z)
        g = np.array([gamma_sp(float(a), z, gamma_c=gc) for a in d.a])
        c = np.array([chi_sp(float(a), z, alpha=al, alpha12=a12, mass_ratio=MU, gamma=gi) for a, gi in zip(d.a, g)])
        return np.concatenate([(d.gamma - g) / d.gamma_err, (d.chi - c) / d.chi_err])

    t0 = time.perf_counter()
    r = least_squares(resid, x0=[0.8, 0.8], bounds=([1e-6, 1e-6], [1 - 1e-6, 1 - 1e-6]), x_scale="jac",
                      xtol=1e-10, ftol=1e-12)
    sec = time.perf_counter() - t0
    cov = np.linalg.inv(r.jac.T @ r.jac)
    return sec, r.x, np.sqrt(np.diag(cov)), float(2 * r.cost), int(r.nfev)


FRESH = """
import time
t0 = time.perf_counter()
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import jaxcouette as jc
t_import = time.perf_counter() - t0
from jaxcouette.fit import FitData, fit_restitution
d = FitData(**{k: (None if v is None else np.asarray(v)) for k, v in DATA.items()})
r = fit_restitution(d, params=("alpha", "alpha12"), intervals=False)
print("RESULT", t_import, time.perf_counter() - t0, r.params["alpha"])
"""
BARE = "import time; t0 = time.perf_counter(); import jaxcouette; print('RESULT', time.perf_counter() - t0)"


def fresh(code, env):
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    return [float(x) for x in out.split("RESULT")[-1].split()]


def cli_csv(path):
    a = np.linspace(0.8, 2.0, 10)
    g = np.asarray(jc.solve_gas(a, alpha=ALPHA).gamma)
    rng = np.random.default_rng(3)
    sg = 0.005 * g
    rows = "".join(f"{float(x)!r},{float(y)!r},{float(e)!r}\n" for x, y, e in zip(a, g + sg * rng.standard_normal(10), sg))
    pathlib.Path(path).write_text("a,gamma,gamma_err\n" + rows)


def timed_cli(path, env):
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "jaxcouette.cli", "fit", str(path), "--params", "alpha"], env=env,
                   check=True, capture_output=True)
    return time.perf_counter() - t0


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--tag", default="")
    p.add_argument("--out", default="benchmarks/results")
    p.add_argument("--skip-scipy", action="store_true")
    p.add_argument("--skip-fresh", action="store_true")
    p.add_argument("--skip-batch", action="store_true")
    args = p.parse_args()
    print(common.machine())
    rows = []

    def row(what, sec, note=""):
        rows.append(dict(what=what, seconds=sec, note=note))
        print(f"  {what:<58} {sec:9.4f} s  {note}", flush=True)

    d = dataset(1)
    t0 = time.perf_counter()
    r = fit_restitution(d, params=PARAMS, intervals=False)
    row("first fit in this process (compile)", time.perf_counter() - t0)
    steady, r = median_time(lambda: fit_restitution(d, params=PARAMS, intervals=False), args.repeats)
    row(f"steady fit, 12 points gamma+chi (median of {args.repeats})", steady, f"{r.iterations} evaluations")
    fit_restitution(d, params=PARAMS)
    t_iv, ri = median_time(lambda: fit_restitution(d, params=PARAMS), max(args.repeats // 2, 1))
    row("  with profile intervals (default)", t_iv, f"{t_iv / steady:.2f}x the steady fit")
    da = dataset(2, a_err=True)
    fit_restitution(da, params=PARAMS, intervals=False)
    t_ae, _ = median_time(lambda: fit_restitution(da, params=PARAMS, intervals=False), max(args.repeats // 2, 1))
    row("  with a_err (profile likelihood)", t_ae, f"{t_ae / steady:.2f}x the steady fit")
    if not args.skip_batch:
        db = dataset(3, n_sets=args.batch)
        t0 = time.perf_counter()
        rb = fit_restitution_batch(db, params=PARAMS, intervals=False)
        t_b1 = time.perf_counter() - t0
        t0 = time.perf_counter()
        rb = fit_restitution_batch(db, params=PARAMS, intervals=False)
        t_b2 = time.perf_counter() - t0
        row(f"batch of {args.batch}: first call", t_b1, f"{t_b1 / t_b2:.2f}x the second call")
        row(f"batch of {args.batch}: second call, per data set", t_b2 / args.batch,
            f"{t_b2 / args.batch / steady:.2f}x the steady fit; converged {int(np.sum(rb.converged))}/{args.batch}")
    if not args.skip_fresh:
        with tempfile.TemporaryDirectory() as cdir:
            env = dict(os.environ, JAXCOUETTE_CACHE_DIR=cdir)
            data = {k: (None if getattr(d, k) is None else np.asarray(getattr(d, k)).tolist())
                    for k in ("a", "gamma", "gamma_err", "chi", "chi_err", "mass_ratio")}
            code = f"DATA = {data!r}\n" + FRESH
            fresh(code, env)  # fills the private cache
            t_imp, t_first, _ = fresh(code, env)
            t_bare = min(fresh(BARE, env)[0] for _ in range(3))
            row("first fit in a fresh process, warm cache (incl. import)", t_first,
                f"{t_first / t_bare:.1f}x the bare import")
            row("  bare `import jaxcouette` (best of 3)", t_bare, f"import incl. jax: {t_imp:.2f} s")
            csv = pathlib.Path(cdir) / "data.csv"
            cli_csv(csv)
            timed_cli(csv, env)
            row("`jaxcouette fit data.csv` (10 points), fresh process, warm cache", timed_cli(csv, env))
    if not args.skip_scipy:
        sec, x, se, chi2, nfev = scipy_fit(d)
        row("SciPy least_squares on quad + brentq residuals", sec, f"{nfev} residual evaluations")
        print(f"\n  speed-up of the steady fit over SciPy: {sec / steady:.0f}x")
        print(f"  {'':10} {'jaxcouette':>24} {'SciPy':>24}")
        for i, k in enumerate(PARAMS):
            print(f"  {k:10} {r.params[k]:.8f} ± {r.stderr[k]:.6f}   {x[i]:.8f} ± {se[i]:.6f}")
            rows.append(dict(what=f"estimate {k}", jaxcouette=r.params[k], jaxcouette_err=r.stderr[k], scipy=x[i],
                             scipy_err=se[i]))
        print(f"  {'chi2':10} {r.loss:24.6f} {chi2:24.6f}")
        rows.append(dict(what="chi2", jaxcouette=r.loss, scipy=chi2))
    out = pathlib.Path(args.out)
    name = "fit_speed" + (f"_{args.tag}" if args.tag else "") + ".csv"
    common.write_rows(rows, out / name, batch=args.batch, repeats=args.repeats, alpha=ALPHA, alpha12=ALPHA12,
                      mass_ratio=MU, a=A.tolist(), params=list(PARAMS), tag=args.tag)
    print(f"wrote {out / name}")


if __name__ == "__main__":
    main()
