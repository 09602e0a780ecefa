"""Bit-identity check of the theory's public results against another revision (issue 24: one
evaluation of the theory at a system, ``system=`` beside the keywords): the keyword calls every
revision has, with the current code and with the package of git revision REV (``git archive`` into a
temporary directory), each in its own process; every number must be equal bit for bit (NaN = NaN).

    python benchmarks/theory_same_bits.py --against main    # record both, compare, print a table
    python benchmarks/theory_same_bits.py --record out.npz  # only record (the importable package)

What is recorded (``record``): solve_gas (both presets), solve_impurity (α12 ≠ α, ω ≠ 1), the critical
point, the sweep tables (one and two tracers, "viscosity"), the figures' theory curves, the fit's
model curves (from α, and from z alone), a velocity marginal of the impurity, the impurity laws, z(α),
and ``dsmc.compare_with_theory`` (theory and difference errors) of small DSMC runs: one scalar tracer,
an ensemble whose members are different systems (α per member) with two tracers, a gas without
tracers ("viscosity"), a Lees–Edwards box — with the DSMC's own measurements beside them.
"""
import argparse
import os
import shutil
import subprocess
import sys
import tempfile


def _put(out, prefix, obj):
    import numpy as np

    if hasattr(obj, "_asdict"):
        obj = obj._asdict()
    if isinstance(obj, dict):
        for k, v in obj.items():
            _put(out, f"{prefix}/{k}", v)
    elif obj is not None:
        out[prefix] = np.asarray(obj, dtype=float)


def record(path):
    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    import jaxcouette as jc
    from jaxcouette import dsmc, figures, sweep
    from jaxcouette.fit import model_curves

    out = {}
    a = np.linspace(0.65, 1.8, 13)
    _put(out, "solve_gas", jc.solve_gas(a, alpha=0.5))
    _put(out, "solve_gas_viscosity", jc.solve_gas(a, alpha=0.5, model="viscosity", errors="nan"))
    _put(out, "solve_impurity", jc.solve_impurity(a, alpha=0.5, mass_ratio=2.0, alpha12=0.7, size_ratio=1.5))
    _put(out, "critical_point", jc.critical_point(alpha=np.array([0.3, 0.5, 0.9])))
    _put(out, "gas_table", sweep.gas_table(a, alpha=0.5))
    _put(out, "impurity_table_two", sweep.impurity_table(a, alpha=0.5, mass_ratio=(2.0, 0.5)))
    _put(out, "impurity_table_viscosity", sweep.impurity_table(a, alpha=0.5, mass_ratio=2.0, alpha12=0.6,
                                                               model="viscosity"))
    _put(out, "theory_curves", {k: v for k, v in figures.theory_curves(points=40).items()})
    _put(out, "model_curves_alpha", model_curves({"alpha": 0.55, "alpha12": 0.6}, a, mass_ratio=2.0))
    _put(out, "model_curves_z", model_curves({"z": 0.3}, a, mass_ratio=2.0, model="viscosity"))
    _put(out, "velocity_marginal", jc.velocity_marginal(np.array([0.2, 1.0]), component="y", a=1.2, alpha=0.5,
                                                        mass_ratio=2.0))
    _put(out, "impurity_rates", jc.impurity_rates(np.array([1.2, 1.5]), alpha=0.5, mass_ratio=2.0))
    _put(out, "zeta_over_nu", jc.zeta_over_nu(0.5, model="viscosity"))
    runs = {
        "dsmc_scalar_tracer": dict(alpha=0.5, wall_speed=12.0, length=8.0, mass_ratio=2.0),
        "dsmc_ensemble_two_systems": dict(alpha=[0.5, 0.6], wall_speed=[12.0, 14.0], length=8.0,
                                          mass_ratio=(2.0, 0.5), alpha12=0.7),
        "dsmc_gas_viscosity": dict(alpha=0.7, wall_speed=10.0, length=8.0, model="viscosity"),
    }
    for name, kw in runs.items():
        m = dsmc.run_couette(particles=400, steps=640, key=3, blocks=32, progress=False, **kw)
        _put(out, f"{name}/measured", {k: getattr(m, k) for k in dsmc.GAS_FIELDS + dsmc.IMPURITY_FIELDS})
        c = dsmc.compare_with_theory(m)
        _put(out, f"{name}/compare", {"theory": c.theory, "difference_err": c.difference_err})
    m = dsmc.run_usf(alpha=0.6, particles=400, steps=400, key=1, mass_ratio=2.0, blocks=32, progress=False)
    c = dsmc.compare_with_theory(m)
    _put(out, "dsmc_usf/compare", {"theory": c.theory, "difference_err": c.difference_err})
    np.savez(path, **out)


def main():
    from dsmc_same_bits import compare

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--against", default=None, help="git revision to compare with (default main)")
    ap.add_argument("--record", default=None, help="record the importable package's numbers to this .npz")
    ap.add_argument("--out", default="out")
    args = ap.parse_args()
    if args.record:
        import warnings

        warnings.simplefilter("ignore")  # the short runs' ShortRunWarning
        return record(args.record)
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    tmp = tempfile.mkdtemp(prefix="jaxcouette-theory-same-bits-")
    try:
        rev = args.against or "main"
        subprocess.run(f"git -C {root} archive {rev} jaxcouette | tar -x -C {tmp}", shell=True, check=True)
        os.makedirs(args.out, exist_ok=True)
        files = []
        for label, path in ((f"revision {rev}", tmp), ("this tree", root)):
            f = os.path.abspath(os.path.join(args.out, f"theory_same_bits_{'ref' if path == tmp else 'now'}.npz"))
            print(f"recording with {label} ...", flush=True)
            env = dict(os.environ, PYTHONPATH=path, JAXCOUETTE_CACHE_DIR="off")
            env.pop("XLA_FLAGS", None)
            subprocess.run([sys.executable, os.path.abspath(__file__), "--record", f], env=env, cwd=tmp, check=True)
            files.append(f)
        print(f"comparing {files[0]} with {files[1]}")
        return 1 if compare(*files) else 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
