r"""The kinetic model measured against inelastic hard spheres (issue 11): Couette DSMC of the
Boltzmann / Boltzmann–Lorentz equations of hard spheres, reduced in both collision-frequency
presets, beside the theory of both presets and the DSMC of the kinetic model itself.

:func:`compare_hard_spheres` runs, at the seed's parameters (α = α12 = 0.5, ω = 1, tracers μ = 2
and 0.5 sharing the gas), one ensemble of wall speeds (members) with ``collisions="hard_spheres"``
and (optionally) the same ensemble with the kinetic model ("gk" preset, docs/theory.md §9). The
hard-sphere run is reduced twice — ν2 of the "gk" law and of the "viscosity" law (the trajectory
is the same; only a, γ, η*, κ*, ... are rescaled) — and every reduction is compared with its
preset's theory at the measured a (:func:`jaxcouette.dsmc.compare_with_theory`, the error of the
difference from the jackknife replicates). Writes ``comparison.csv`` (one row per operator,
reduction, wall speed and tracer), ``comparison.json`` (settings, per-preset summary:
mean |DSMC − theory| per quantity; :func:`jaxcouette.metadata.run_metadata`), ``theory_<preset>.csv``
and figures ``compare_fig1a_gamma.png``, ``compare_fig1b_chi.png``, ``compare_fig2a_eta1_N1.png``,
``compare_fig2b_M1.png`` (+ ``compare_figures.png``).

Units: ``runs`` are (U_w, L_sim) in the DSMC's simulation units (k_B = m2 = T_w = 1; L_sim is
the ``length`` of :func:`jaxcouette.dsmc.run_couette`, L_sim/√2 mean free paths, both operators). Limits: short runs give
error bars of a few per cent; at the largest shear rates the γ > 0 bulk is only a few mean free
paths wide (docs/theory.md §3), so the bulk fits there carry a systematic error from the Knudsen layers.
Float64 must be enabled by the caller (the CLI does it).
"""
from __future__ import annotations

import csv
import dataclasses
import json
import pathlib
import time
from typing import NamedTuple

import numpy as np

__all__ = ["COMPARE_RUNS", "COMPARE_KEYS", "ComparisonResult", "compare_hard_spheres"]

#: (U_w, L_sim) of the default runs: below a_th ("gk") up to the largest shear rates of the seed.
COMPARE_RUNS = ((7.0, 10.0), (12.0, 10.0), (20.0, 8.0), (30.0, 6.0), (45.0, 5.0))
#: The quantities compared (gas: γ, η*, N, M; tracer: χ, η1*, N1, M1).
COMPARE_KEYS = ("gamma", "eta", "N", "M", "chi", "eta1", "N1", "M1")
_IMP = ("chi", "eta1", "N1", "M1")


class ComparisonResult(NamedTuple):
    """Output of :func:`compare_hard_spheres`: the CSV rows (dicts), the per-preset summary
    (``summary[preset][key]`` = mean |hard spheres − theory| and its mean error), the written
    paths and the settings."""

    rows: list
    summary: dict
    paths: list
    settings: dict


def _rows(m, cmp, *, operator, reduction, runs, mass_ratios):
    out = []
    for i, (u, L) in enumerate(runs):
        for j, mu in enumerate(mass_ratios):
            r = dict(operator=operator, reduction=reduction, U_w=u, L_sim=L, mu=mu)
            r["a"], r["a_err"] = float(np.asarray(m.a)[i]), float(np.asarray(m.a_err)[i])
            for k in COMPARE_KEYS:
                v = np.asarray(getattr(m, k))[i]
                e = np.asarray(getattr(m, k + "_err"))[i]
                t = np.asarray(cmp.theory[k])[i]
                d = np.asarray(cmp.difference_err[k])[i]
                if k in _IMP:
                    v, e, t, d = v[j], e[j], t[j], d[j]
                r[k], r[k + "_err"], r[k + "_theory"], r[k + "_diff_err"] = map(float, (v, e, t, d))
            out.append(r)
    return out


def _summary(rows):
    """Mean |DSMC − theory| and mean difference error per quantity, per (operator, reduction)."""
    out = {}
    for key in sorted({(r["operator"], r["reduction"]) for r in rows}):
        sel = [r for r in rows if (r["operator"], r["reduction"]) == key]
        s = {}
        for k in COMPARE_KEYS:
            use = sel if k in _IMP else [r for r in sel if r["mu"] == sel[0]["mu"]]
            d = np.array([r[k] - r[k + "_theory"] for r in use])
            e = np.array([r[k + "_diff_err"] for r in use])
            ok = np.isfinite(d)
            s[k] = dict(mean_abs_diff=float(np.mean(np.abs(d[ok]))) if ok.any() else float("nan"),
                        mean_rel_diff=float(np.mean(np.abs(d[ok] / np.array([r[k + "_theory"] for r in use])[ok])))
                        if ok.any() else float("nan"),
                        mean_err=float(np.mean(e[ok])) if ok.any() else float("nan"), points=int(ok.sum()))
        out[f"{key[0]}/{key[1]}"] = s
    return out


def _plot(out, theory, rows, mass_ratios):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"gk": "k", "viscosity": "tab:red"}
    panels = {"1a": ("gamma", "γ", "compare_fig1a_gamma"), "1b": ("chi", "χ = T1/T2", "compare_fig1b_chi"),
              "2a": ("eta1", "η1* (filled), N1 (open)", "compare_fig2a_eta1_N1"),
              "2b": ("M1", "M1", "compare_fig2b_M1")}

    def draw(ax, name):
        key, label, _ = panels[name]
        for preset, th in theory.items():
            c = colors[preset]
            keys = [key] if name != "2a" else ["eta1", "N1"]
            for kk in keys:
                for j, mu in enumerate(mass_ratios):
                    if j > 0 and (kk not in _IMP or name != "1b"):
                        continue
                    col = kk if kk not in _IMP else f"{kk}_mu{mu:g}"
                    ls = "-" if j == 0 else "--"
                    ax.plot(th["a2"], th[col], ls, color=c, lw=1.3,
                            label=f"theory {preset}" + (f", μ={mu:g}" if kk in _IMP else "") if kk == keys[0] else None)
            ax.axvline(th["a_th"] ** 2, color=c, ls=":", lw=0.8)
        bgk_red = next((r["reduction"] for r in rows if r["operator"] == "bgk"), "gk")
        for r_op, r_red, marker in (("hard_spheres", "gk", "o"), ("hard_spheres", "viscosity", "s"),
                                    ("bgk", bgk_red, "^")):
            keys = [key] if name != "2a" else ["eta1", "N1"]
            for kk in keys:
                for j, mu in enumerate(mass_ratios):
                    if (kk not in _IMP or name != "1b") and j > 0:
                        continue
                    sel = [r for r in rows if r["operator"] == r_op and r["reduction"] == r_red and r["mu"] == mu]
                    if not sel:
                        continue
                    a = np.array([r["a"] for r in sel])
                    c = colors[r_red] if r_op == "hard_spheres" else "tab:blue"
                    filled = (kk != "N1") and j == 0
                    ax.errorbar(a ** 2, [r[kk] for r in sel], xerr=2 * a * np.array([r["a_err"] for r in sel]),
                                yerr=[r[kk + "_err"] for r in sel], fmt=marker, color=c, mfc=c if filled else "white",
                                ms=5, capsize=2, lw=0.8,
                                label=(("hard spheres, " + r_red + " reduction") if r_op == "hard_spheres"
                                       else f"DSMC kinetic model ({bgk_red})") if kk == keys[0] and j == 0 else None)
        ax.set_xlabel("a²")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)

    paths = []
    for name, (_, _, stem) in panels.items():
        fig, ax = plt.subplots(figsize=(5.6, 4.4))
        draw(ax, name)
        ax.set_title(f"Fig. {name}: α = α12 = 0.5, ω = 1", fontsize=9)
        fig.tight_layout()
        p = pathlib.Path(out) / f"{stem}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths.append(p)
    fig, axs = plt.subplots(2, 2, figsize=(11.5, 9))
    for ax, name in zip(axs.ravel(), panels):
        draw(ax, name)
        ax.set_title(f"Fig. {name}", fontsize=9)
    fig.suptitle("Kinetic model (theory: gk, viscosity; DSMC) vs inelastic hard spheres (DSMC)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    p = pathlib.Path(out) / "compare_figures.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    paths.append(p)
    return paths


def compare_hard_spheres(*, out, alpha=None, mass_ratios=None, runs=COMPARE_RUNS,
                         particles=10_000, steps=8000, key=0, kinetic_model=True, points=160,
                         a_max=1.8, figures=True, progress=True, devices=None, system=None) -> ComparisonResult:
    r"""Hard-sphere Couette DSMC vs the kinetic model (theory of both presets and BGK DSMC).

    Args:
        out: output directory (created).
        alpha: α = α12 (seed: 0.5); ω = 1.
        mass_ratios: tracer mass ratios μ (seed: 2, 0.5; tracers share the gas of each member).
        system: a :class:`~jaxcouette.System` in place of ``alpha`` and ``mass_ratios`` (its α,
            tracer species with their α12 and ω; its model, a preset, is the kinetic-model DSMC's;
            keywords given as well must equal its values). Default: the seed's.
        runs: (U_w, L_sim) per ensemble member, simulation units (see the module docstring).
        particles: particles per species; steps: steps per run (3/8 transient).
        key: PRNG seed (the same for both operators).
        kinetic_model: also run the kinetic-model DSMC (the system's preset, default "gk").
        points, a_max: theory grid (extended to 1.05 × the largest measured a of each reduction).
        figures: write the PNG figures (needs matplotlib).
        progress, devices: as in :func:`jaxcouette.dsmc.simulate`.

    Returns:
        :class:`ComparisonResult`.
    """
    from . import dsmc
    from ._validate import scalar
    from .figures import theory_curves
    from .metadata import run_metadata
    from .system import System, resolve

    if system is None:
        alpha = 0.5 if alpha is None else scalar("alpha", alpha, 0.0, 1.0, lo_open=True)
        system = System.of(alpha=alpha, alpha12=alpha, mass_ratio=tuple(
            float(m) for m in ((2.0, 0.5) if mass_ratios is None else mass_ratios)))
    else:
        resolve(system, "compare_hard_spheres", require=("alpha", "tracers"), alpha=alpha,
                mass_ratio=None if mass_ratios is None else tuple(float(m) for m in mass_ratios))
    if system.model not in ("gk", "viscosity"):
        raise ValueError(f"compare_hard_spheres: the system's model must be a preset ('gk' or 'viscosity'), got "
                         f"{system.model!r}")
    system = dataclasses.replace(system, scalar_tracer=False)  # one result column per tracer species
    alpha, mass_ratios = system.alpha, tuple(t.mass_ratio for t in system.tracers)
    scalar("particles", particles, 2, integer=True)
    scalar("steps", steps, 1, integer=True)
    runs = tuple((float(u), float(L)) for u, L in runs)
    if not runs:
        raise ValueError("runs must hold at least one (wall_speed, L_sim) pair")
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    uw = [u for u, _ in runs]
    length = np.array([L for _, L in runs])
    t0 = time.perf_counter()
    rows, timings = [], {}
    ops = ("hard_spheres", "bgk") if kinetic_model else ("hard_spheres",)
    for op in ops:
        t = time.perf_counter()
        red = "gk" if op == "hard_spheres" else system.model
        m, res = dsmc.run_couette(system=dataclasses.replace(system, model=red), wall_speed=uw, length=length,
                                  particles=particles, steps=steps, key=key, collisions=op, progress=progress,
                                  devices=devices, return_result=True)
        timings[op] = time.perf_counter() - t
        rows += _rows(m, dsmc.compare_with_theory(m), operator=op, reduction=red, runs=runs,
                      mass_ratios=mass_ratios)
        if op == "hard_spheres":  # the same trajectory, reduced with the viscosity preset's ν2
            rv = dataclasses.replace(res, scene=dataclasses.replace(res.scene, model="viscosity"))
            mv = dsmc.measure(rv)
            rows += _rows(mv, dsmc.compare_with_theory(mv), operator=op, reduction="viscosity",
                          runs=runs, mass_ratios=mass_ratios)
    theory = {}
    for p in ("gk", "viscosity"):  # the lines cover every measured a of that reduction
        a_meas = [r["a"] for r in rows if r["reduction"] == p and np.isfinite(r["a"])]
        top = max([a_max] + [1.05 * a for a in a_meas])
        theory[p] = theory_curves(system=dataclasses.replace(system, model=p), points=points, a_max=top)
    paths = []
    with open(out / "comparison.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    paths.append(out / "comparison.csv")
    for p, th in theory.items():
        cols = [k for k, v in th.items() if np.ndim(v) == 1]
        with open(out / f"theory_{p}.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(cols)
            w.writerows(np.column_stack([th[k] for k in cols]).tolist())
        paths.append(out / f"theory_{p}.csv")
    summary = _summary(rows)
    one = lambda k: (lambda v: v[0] if len(set(v)) == 1 else v)([getattr(t, k) for t in system.tracers])  # noqa: E731
    settings = dict(alpha=alpha, alpha12=one("alpha12"), size_ratio=one("size_ratio"), mass_ratios=list(mass_ratios),
                    system=system.to_dict(),
                    runs=[list(r) for r in runs], particles=particles, steps=steps, key=key,
                    operators=list(ops), seconds=timings, total_seconds=time.perf_counter() - t0)
    with open(out / "comparison.json", "w") as f:
        json.dump(run_metadata(**settings, summary=summary), f, indent=1)
    paths.append(out / "comparison.json")
    if figures:
        paths += _plot(out, theory, rows, mass_ratios)
    return ComparisonResult(rows, summary, paths, settings)
