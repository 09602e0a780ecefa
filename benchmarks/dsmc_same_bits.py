"""Bit-identity check of the DSMC against another revision: the same scenes at fixed keys with the
current code and with the package of git revision REV (``git archive`` into a temporary directory),
each in its own process; every final particle state, every block sum and histogram, every field
of ``measure`` and of ``run_hcs`` must be equal bit for bit (NaN = NaN).

    python benchmarks/dsmc_same_bits.py --against main      # record both, compare, print a table
    python benchmarks/dsmc_same_bits.py --record out.npz    # only record (the importable package)

Scenes (small, a few seconds each; every code path of the loop: tracers or none, several tracers,
an ensemble, float32, hard spheres, velocity histograms, an event-table overflow redone, USF, HCS):
see ``SCENES``. Only calls that exist in both revisions are used.
"""
import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

ENS = dict(alpha=[0.5, 1.0], wall_speed=[4.0, 0.0], wall_temperature=[1.0, 2.0], length=8.0,
           particles=2000, cells=20, mass_ratio=[[2.0], [3.0]], alpha12=[[0.5], [1.0]])
RUN = dict(key=7, steps=600, transient=100, blocks=5)

SCENES = {
    # name: (builder, builder kwargs, simulate kwargs)
    "couette_ensemble_tracer": ("couette", ENS, RUN),
    "couette_gas_only": ("couette", dict(alpha=0.7, wall_speed=10.0, length=8.0, particles=3000, cells=30),
                         dict(key=3, steps=500, transient=100, blocks=4)),
    "couette_two_tracers": ("couette", dict(alpha=0.5, wall_speed=[4.0, 6.0], length=8.0, particles=1000, cells=10,
                                            mass_ratio=(2.0, 0.5)), dict(key=5, steps=400, transient=100, blocks=4)),
    "couette_float32": ("couette", dict(alpha=0.6, wall_speed=8.0, length=6.0, particles=2000, cells=20,
                                        mass_ratio=2.0, precision="float32"), dict(key=11, steps=400, blocks=4)),
    "couette_hard_spheres": ("couette", dict(alpha=0.5, wall_speed=6.0, length=8.0, particles=1200, cells=40,
                                             dt=0.01, collisions="hard_spheres", mass_ratio=2.0),
                             dict(key=11, steps=200, transient=20, blocks=4)),
    "couette_histograms": ("couette", dict(alpha=0.5, wall_speed=6.0, length=8.0, particles=2000, cells=20,
                                           mass_ratio=2.0, velocity_histograms=True),
                           dict(key=2, steps=300, transient=50, blocks=4)),
    "couette_tiny_tables": ("couette", dict(alpha=0.5, wall_speed=4.0, length=8.0, particles=1500, cells=15,
                                            mass_ratio=2.0), dict(key=9, steps=300, transient=50, blocks=3,
                                                                  tables=(8, 1))),
    "usf_tracer": ("usf", dict(alpha=0.5, particles=3000, mass_ratio=2.0), dict(key=11, steps=400, transient=100,
                                                                                 blocks=4)),
    "usf_hard_spheres": ("usf", dict(alpha=0.7, particles=2000, collisions="hard_spheres", mass_ratio=0.5),
                         dict(key=4, steps=300, transient=50, blocks=4)),
}
HCS = {
    "hcs_hard_spheres_two_tracers": dict(alpha=0.5, particles=2000, steps=300, transient=60, blocks=8, key=0,
                                         mass_ratio=(2.0, 0.5), alpha12=0.5),
    "hcs_bgk": dict(alpha=0.6, particles=500, steps=80, transient=10, blocks=7, key=1, collisions="bgk"),
    "hcs_hard_spheres_gas": dict(alpha=0.8, particles=1500, steps=150, key=3, chunk_steps=7),
}


def record(path):
    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    from jaxcouette import dsmc

    out, times = {}, {}
    for name, (builder, kw, run) in ({} if os.environ.get("SAME_BITS_ONLY_HCS") else SCENES).items():
        t = time.perf_counter()
        scene, params = getattr(dsmc, builder)(**kw)
        r = dsmc.simulate(scene, params, **run)
        out[f"{name}/key"] = np.asarray(jax.random.key_data(r.state.key))
        out[f"{name}/step"] = np.asarray(r.state.step)
        for s, sp in enumerate(r.state.species):
            for f in ("y", "v", "aux"):
                out[f"{name}/state{s}_{f}"] = np.asarray(getattr(sp, f))
        for k, v in r.sums.items():
            out[f"{name}/sums_{k}"] = np.asarray(v)
        for k, v in (getattr(r, "histograms", None) or {}).items():
            out[f"{name}/hist_{k}"] = np.asarray(v)
        m = dsmc.measure(r)
        for k, v in m.to_dict().items():
            if k not in ("params", "scene", "run"):
                out[f"{name}/m_{k}"] = np.asarray(v, dtype=float)
        for k, v in m.replicates.items():
            out[f"{name}/rep_{k}"] = np.asarray(v)
        times[name] = time.perf_counter() - t
    for name, kw in HCS.items():
        t = time.perf_counter()
        h = dsmc.run_hcs(**kw)
        for k in ("zeta_star", "zeta_star_err", "a2", "a2_err", "chi", "chi_err", "block_values", "steps",
                  "transient", "zeta_star_neff", "a2_neff", "chi_neff"):
            v = getattr(h, k)
            out[f"{name}/{k}"] = np.asarray(np.nan if v is None else v, dtype=float)
        times[name] = time.perf_counter() - t
    np.savez(path, **out)
    for k, v in times.items():
        print(f"  {k:32s} {v:6.1f} s", flush=True)


def compare(a, b):
    import numpy as np

    rows, bad = {}, 0
    with np.load(a) as fa, np.load(b) as fb:
        ka, kb = set(fa.files), set(fb.files)
        for k in sorted(ka | kb):
            scene = k.split("/")[0]
            n, same = rows.get(scene, (0, 0))
            ok = k in ka and k in kb and fa[k].shape == fb[k].shape and fa[k].dtype == fb[k].dtype and (
                np.array_equal(fa[k], fb[k], equal_nan=fa[k].dtype.kind == "f"))
            if not ok:
                bad += 1
                print(f"  DIFFERENT: {k}", flush=True)
            size = int(fa[k].size) if k in ka else 0
            rows[scene] = (n + size, same + (size if ok else 0))
    print(f"{'scene':34s} {'numbers compared':>17s} {'bit-identical':>14s}")
    for s, (n, same) in rows.items():
        print(f"{s:34s} {n:17d} {same:14d}")
    return bad


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--against", default=None, help="git revision to compare with")
    ap.add_argument("--record", default=None, help="record the importable package's numbers to this .npz")
    ap.add_argument("--compare", nargs=2, default=None, metavar="NPZ", help="compare two recordings")
    ap.add_argument("--out", default="out")
    args = ap.parse_args()
    if args.record:
        return record(args.record)
    if args.compare:
        return 1 if compare(*args.compare) else 0
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(here)
    tmp = tempfile.mkdtemp(prefix="jaxcouette-same-bits-")
    try:
        rev = args.against or "main"
        subprocess.run(f"git -C {root} archive {rev} jaxcouette | tar -x -C {tmp}", shell=True, check=True)
        os.makedirs(args.out, exist_ok=True)
        files = []
        for label, path in ((f"revision {rev}", tmp), ("this tree", root)):
            f = os.path.join(args.out, f"same_bits_{'ref' if path == tmp else 'now'}.npz")
            print(f"recording with {label} ...", flush=True)
            env = dict(os.environ, PYTHONPATH=path, JAXCOUETTE_CACHE_DIR="off")
            env.pop("XLA_FLAGS", None)
            subprocess.run([sys.executable, os.path.abspath(__file__), "--record", f], env=env, cwd=tmp, check=True)
            files.append(f)
        import jax

        print(f"jax {jax.__version__}; comparing {files[0]} with {files[1]}")
        return 1 if compare(*files) else 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
