r"""Reproduction of the seed paper's Figs. 1 and 2 (granular gas + impurity, α = α12 = 0.5, ω = 1).

* Fig. 1(a): curvature γ vs a²;  Fig. 1(b): χ = T1/T2 vs a² for μ = m1/m2 = 2 and 0.5;
* Fig. 2(a): η1* and N1 vs a² (μ = 2);  Fig. 2(b): M1 vs a² (μ = 2).

Theory lines on both branches (γ > 0 for a > a_th, black; the γ < 0 continuation for a_c < a < a_th,
blue), a_th and a_c marked; DSMC symbols with jackknife error bars, either from short runs made here
(:func:`run_dsmc_points`) or from the cached data set shipped in ``jaxcouette/data/dsmc_cache.json``
(:func:`load_cached_points`).  Used by ``jaxcouette figures`` (:mod:`jaxcouette.cli`).

Kinetic-solver lines (issue 26): the deterministic solution of the same kinetic model in the same
finite channels (:mod:`jaxcouette.kinetic`), reduced exactly as the DSMC — along the DSMC's channels
(and below them, down through a_c) and in a wider channel — computed by :func:`run_kinetic_lines` or
read from ``jaxcouette/data/kinetic_cache.json`` (:func:`load_kinetic_lines`). They answer the seed
paper's open question numerically: what the finite channel gives below a_th, where the theory is a
continuation, and below a_c, where it has no solution.

Every function takes ``system=`` (a :class:`~jaxcouette.System`: α, model, tracer species;
default :data:`SEED`, the seed paper's) — ``jaxcouette figures --system s.json`` draws the same
figures for another system (the mass ratios of its tracers in place of 2 and 0.5). The theory comes
from :func:`jaxcouette.theory_at`; the matplotlib helpers from :mod:`jaxcouette.plotting`.

Float64 must be enabled by the caller (the CLI does it).
"""
from __future__ import annotations

import csv
import json
import pathlib
import time

import numpy as np

from .plotting import branch_plot, data_points, mark_thresholds, new_figure
from .system import System

ALPHA = 0.5
MASS_RATIOS = (2.0, 0.5)
#: The seed paper's system: α = α12 = 0.5, ω = 1, tracers μ = 2 and 0.5, the "gk" preset.
SEED = System.of(alpha=ALPHA, mass_ratio=MASS_RATIOS)
# (U_w, L_sim) of the DSMC runs: docs/theory.md §9.5 runs D (γ < 0), A2 (near a_th), B2 (γ > 0)
# (U_w, L_sim): measured a = 0.64, 0.83, 1.06 (docs/theory.md §9.5 runs D, A2, B2), 1.33, 1.50, 1.77 —
# from below a_th = 0.7655 to the top of the seed's range; the narrow channels that reach a ≈ 1.75
# are only 3–4 mean free paths wide (their bulk window is closer to the walls)
DSMC_RUNS = ((7.0, 10.0), (12.0, 10.0), (20.0, 8.0), (30.0, 6.0), (34.0, 5.0), (40.0, 4.0))
DSMC_KEYS = ("a", "gamma", "eta", "N", "M", "chi", "eta1", "N1", "M1")
CACHE_FILE = pathlib.Path(__file__).parent / "data" / "dsmc_cache.json"
KINETIC_CACHE_FILE = pathlib.Path(__file__).parent / "data" / "kinetic_cache.json"
#: kinetic-solver lines: name -> (label, [(U_w, L_sim), ...]). "dsmc_channels" follows the DSMC's six
#: channels (interpolated between them) and continues below them at L = 10 down through a_c;
#: "wide" is a channel of 20 (14 mean free paths) over the shear rates it reaches
KINETIC_LINES = {
    "dsmc_channels": ("kinetic solver, DSMC channels",
                      tuple((u, 10.0) for u in (3.0, 4.0, 5.0, 6.0)) + tuple(
                          (float(u), float(L)) for (u0, L0), (u1, L1) in zip(DSMC_RUNS[:-1], DSMC_RUNS[1:])
                          for u, L in ((u0, L0), (0.5 * (u0 + u1), 0.5 * (L0 + L1)))) + (DSMC_RUNS[-1],)),
    "wide": ("kinetic solver, L = 20", tuple((float(u), 20.0) for u in (10.0, 14.0, 18.0, 22.0, 26.0, 32.0, 40.0))),
}
KINETIC_KEYS = ("a", "gamma", "eta", "N", "M", "chi", "eta1", "N1", "M1")


def _log(progress, msg):
    if progress:
        print(msg, flush=True)


# ----------------------------------------------------------------------------------- theory
def theory_curves(*, alpha=None, model=None, mass_ratios=None, points=240, a_max=1.8, system=None):
    """Theory on a grid a_c < a <= a_max (clustered near a_c, where γ(a) has a vertical tangent).

    ``system`` (default :data:`SEED`), or ``alpha``, ``model``, ``mass_ratios`` (the seed's where
    not given; α12 = α, ω = 1). Returns a dict of numpy arrays: ``a, a2, gamma, branch`` (+1 for
    γ >= 0, −1 for the γ < 0 continuation), the gas rheology and ``chi_mu<μ>, eta1_mu<μ>,
    N1_mu<μ>, M1_mu<μ>`` for every tracer species, plus the scalars ``a_th, a_c, gamma_c, z``.
    """
    from .sweep import shear_grid, theory_table

    system = _system(system, alpha, model, mass_ratios)
    a, cp = shear_grid(system=system, a_max=a_max, points=points, cluster=True)
    if not a_max > float(cp.a_th):
        raise ValueError(f"a_max = {a_max} must exceed a_th = {float(cp.a_th):.6g}")
    a[0] = float(cp.a_c) * (1 + 1e-9)
    out = theory_table(a, system=system)
    ok = np.all([out[f"result_mu{t.mass_ratio:g}"] == 0 for t in system.tracers], axis=0) & (out["result"] == 0)
    out["converged"] = ok.astype(float)
    out.update(a_th=float(cp.a_th), a_c=float(cp.a_c), gamma_c=float(cp.gamma_c), z=float(cp.z))
    return out


def _system(system, alpha=None, model=None, mass_ratios=None):
    """``system``, or the seed's system with the keywords given (the one rule beside a system)."""
    from .system import resolve

    if system is not None:
        resolve(system, "figures", alpha=alpha, model=model,
                mass_ratio=None if mass_ratios is None else tuple(float(m) for m in mass_ratios))
        return system
    return System.of(alpha=ALPHA if alpha is None else alpha, model="gk" if model is None else model,
                     mass_ratio=tuple(MASS_RATIOS if mass_ratios is None else (float(m) for m in mass_ratios)))


# ------------------------------------------------------------------------------------- DSMC
#: Legend label of the simulation symbols: which DSMC (the BGK-type kinetic model, docs/theory.md §9).
DSMC_LABEL = "DSMC (kinetic model)"
#: Point fields besides DSMC_KEYS (with _err): the jackknife covariances a fit with errors in a needs.
DSMC_COVARIANCES = ("cov_a_gamma", "cov_a_chi")


def run_dsmc_points(*, alpha=None, runs=DSMC_RUNS, mass_ratios=None, particles=5000,
                    steps=4000, key=0, model=None, progress=True, devices=None, system=None):
    """Couette DSMC at every (U_w, L_sim) of ``runs`` with every mass ratio, as **one** ensemble
    run: the wall speeds are the members (one compiled program), the mass ratios are impurity
    species sharing each member's gas (tracers do not act on the gas). ``system`` (default
    :data:`SEED`) or ``alpha``, ``model``, ``mass_ratios`` as in :func:`theory_curves`. Returns a
    list of point dicts (one per wall speed and mass ratio)."""
    from jaxcouette import dsmc

    system = _system(system, alpha, model, mass_ratios)
    mass_ratios = tuple(t.mass_ratio for t in system.tracers)

    uw = [float(u) for u, _ in runs]
    lsim = np.array([float(L) for _, L in runs])
    _log(progress, f"[figures] DSMC ({DSMC_LABEL}): one ensemble of {len(runs)} wall speeds "
                   f"(U_w = {', '.join(f'{u:g}' for u in uw)}) x {len(mass_ratios)} impurity species "
                   f"(mu = {', '.join(f'{m:g}' for m in mass_ratios)}), {particles} particles/species, "
                   f"{steps} steps ...")
    t0 = time.perf_counter()
    m = dsmc.run_couette(system=_species(system), wall_speed=uw, length=lsim, particles=particles, steps=steps,
                         key=key, progress=progress, devices=devices)
    dt = time.perf_counter() - t0
    points = []
    for i, (u, L) in enumerate(zip(uw, lsim)):
        for j, mu in enumerate(mass_ratios):
            p = {"U_w": u, "L_sim": float(L), "mu": float(mu), "particles": int(particles),
                 "steps": int(steps), "key": int(key), "seconds": dt}
            for k in DSMC_KEYS:  # gas fields: one value per member; impurity fields: per species
                v, e = np.asarray(getattr(m, k))[i], np.asarray(getattr(m, k + "_err"))[i]
                p[k], p[k + "_err"] = (float(v[j]), float(e[j])) if v.ndim else (float(v), float(e))
            p["cov_a_gamma"] = float(m.cov_a_gamma[i])
            p["cov_a_chi"] = float(m.cov_a_chi[i, j])
            points.append(p)
            _log(progress, f"[figures]   U_w = {u:g}, mu = {mu:g}: a = {p['a']:.4f} ± {p['a_err']:.4f}, "
                           f"gamma = {p['gamma']:.4f} ± {p['gamma_err']:.4f}, chi = {p['chi']:.4f} ± "
                           f"{p['chi_err']:.4f}")
    _log(progress, f"[figures]   DSMC done in {dt:.1f} s")
    return points


def _species(system):
    """The system with its tracers as species (one result column each, also for one tracer)."""
    import dataclasses

    return dataclasses.replace(system, scalar_tracer=False)


def load_cached_points(path=CACHE_FILE, *, system=None):
    """The shipped DSMC data set: (list of point dicts, settings dict). With ``system``:
    ValueError naming what differs when the data set is of another system (its ``settings["system"]``,
    or for older files its α, model and mass ratios with α12 = α and ω = 1)."""
    path = pathlib.Path(path)
    if not path.exists():
        raise ValueError(f"cached DSMC data set not found: {path}")
    d = json.loads(path.read_text())
    settings = d.get("settings", {})
    if system is not None:
        mus = tuple(dict.fromkeys(float(p["mu"]) for p in d["points"]))
        have = (System.from_dict(settings["system"]) if "system" in settings else
                System.of(alpha=settings.get("alpha", ALPHA), model=settings.get("model", "gk"), mass_ratio=mus))
        diff = _species(system).differences(_species(have))
        if diff:
            raise ValueError(f"the cached DSMC data set {path} is of another system ({'; '.join(diff)}): "
                             "run the DSMC for this system (drop --no-dsmc)")
    return d["points"], settings


def run_kinetic_lines(*, alpha=None, mass_ratios=None, lines=None, discretisation=None, progress=True,
                      system=None):
    """The kinetic solver (:func:`jaxcouette.kinetic.solve_couette`) along every line of
    :data:`KINETIC_LINES` (one ensemble per line) for ``system`` (default :data:`SEED`; or
    ``alpha``, ``mass_ratios`` as in :func:`theory_curves`). Returns ``(lines, settings)``:
    name -> list of point dicts (U_w, L_sim, mu and :data:`KINETIC_KEYS` with ``_err``, the
    discretisation-error estimates)."""
    from jaxcouette import kinetic

    system = _system(system, alpha, None, mass_ratios)
    mass_ratios = tuple(t.mass_ratio for t in system.tracers)
    lines = KINETIC_LINES if lines is None else lines
    disc = discretisation or kinetic.Discretisation(cells=100, vx=40, vy=40, members_per_call=4)
    out = {}
    t0 = time.perf_counter()
    for name, (label, runs) in lines.items():
        U = [u for u, _ in runs]
        L = [l for _, l in runs]
        _log(progress, f"[figures] kinetic solver, {label}: {len(runs)} channels ...")
        r = kinetic.solve_couette(system=system, wall_speed=U, length=L, discretisation=disc,
                                  error_estimate=True, progress=progress)
        pts = []
        for i, (u, l) in enumerate(runs):
            for j, mu in enumerate(mass_ratios):
                p = {"line": name, "U_w": u, "L_sim": l, "mu": float(mu)}
                for k in KINETIC_KEYS:
                    v, e = np.asarray(r.fields[k])[i], np.asarray(r.fields[k + "_err"])[i]
                    p[k], p[k + "_err"] = (float(v[j]), float(e[j])) if v.ndim else (float(v), float(e))
                p["couette_class"] = int(r.couette_class()[i])
                pts.append(p)
        out[name] = pts
    settings = dict(alpha=system.alpha, mass_ratios=list(mass_ratios), system=system.to_dict(),
                    discretisation=disc.to_dict(),
                    lines={k: [v[0], [list(x) for x in v[1]]] for k, v in lines.items()},
                    seconds=time.perf_counter() - t0)
    return out, settings


def save_kinetic_lines(lines, settings, path=KINETIC_CACHE_FILE):
    """Write kinetic-solver lines (+ :func:`jaxcouette.metadata.run_metadata` of ``settings``)."""
    from jaxcouette.metadata import run_metadata

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = run_metadata(**settings)
    path.write_text(json.dumps({"settings": meta["settings"], "metadata": meta, "lines": lines}, indent=1))


def load_kinetic_lines(path=KINETIC_CACHE_FILE):
    """The shipped kinetic-solver lines: (name -> point list, settings)."""
    path = pathlib.Path(path)
    if not path.exists():
        raise ValueError(f"cached kinetic-solver lines not found: {path}")
    d = json.loads(path.read_text())
    return d["lines"], d.get("settings", {})


def save_cache(points, path, settings):
    """Write a DSMC data set (points + :func:`jaxcouette.metadata.run_metadata` of ``settings``)."""
    from jaxcouette.metadata import run_metadata

    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = run_metadata(**dict(settings, label=DSMC_LABEL))
    path.write_text(json.dumps({"settings": meta["settings"], "metadata": meta, "points": points}, indent=1))


# ---------------------------------------------------------------------------------- output
def write_theory_csv(th, path):
    cols = [k for k, v in th.items() if isinstance(v, np.ndarray)]
    data = np.column_stack([th[c] for c in cols])
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")


def write_points_csv(points, path):
    path = pathlib.Path(path)
    if not points:
        path.write_text("")
        return
    cols = list(points[0].keys())
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for p in points:
            w.writerow(p)


_KINETIC_STYLE = {"dsmc_channels": dict(color="tab:red", ls="-", marker=".", ms=5),
                  "wide": dict(color="darkorange", ls="--", marker="x", ms=4)}


def _kinetic_line(ax, kin, key, mu=None, label=True, ls=None):
    """Solver lines of ``key`` (per tracer ``mu`` for impurity fields), ordered by a."""
    if not kin:
        return
    for name, pts in kin.items():
        pp = [p for p in pts if mu is None or abs(p["mu"] - mu) < 1e-9]
        if mu is None:  # gas fields: one point per channel
            seen, q = set(), []
            for p in pp:
                if (p["U_w"], p["L_sim"]) not in seen:
                    seen.add((p["U_w"], p["L_sim"]))
                    q.append(p)
            pp = q
        pp = sorted(pp, key=lambda p: p["a"])
        if not pp:
            continue
        st = dict(_KINETIC_STYLE.get(name, dict(color="tab:purple", ls="-", marker=".")))
        if ls is not None:
            st["ls"] = ls
        a = np.array([p["a"] for p in pp])
        y = np.array([p[key] for p in pp])
        lab = pp[0].get("label") or name
        ax.plot(a ** 2, y, lw=1.2, label=(lab if label else None), zorder=4, **st)


def _panel(ax, name, th, pts, mass_ratios=MASS_RATIOS, kin=None):
    """Draw one panel (name: '1a', '1b', '2a', '2b'); ``mass_ratios``: the tracers of the theory
    lines (the first one's rheology in Fig. 2); ``kin``: kinetic-solver lines or None."""
    mus = tuple(mass_ratios)
    mu_pts = {mu: [p for p in pts if abs(p["mu"] - mu) < 1e-9] for mu in mus}
    mu0 = mus[0]
    if name == "1a":
        branch_plot(ax, th, th["gamma"], "-", "theory")
        _kinetic_line(ax, kin, "gamma")
        # the impurity is a tracer: runs with the same key share the gas, so plot each U_w once
        data_points(ax, mu_pts[mu0] or pts, "gamma", True, DSMC_LABEL)
        ax.axhline(0, color="gray", lw=0.6)
        ax.set_ylabel(r"$\gamma$")
        ax.set_title(r"(a) curvature parameter $\gamma$")
        ax.legend(loc="lower right", fontsize=9)
    elif name == "1b":
        for j, (mu, ls) in enumerate(zip(mus, ("-", "--", ":", "-."))):
            branch_plot(ax, th, th[f"chi_mu{mu:g}"], ls, rf"theory, $\mu={mu:g}$")
        for j, mu in enumerate(mus):
            _kinetic_line(ax, kin, "chi", mu=mu, label=j == 0, ls=None if j == 0 else ":")
        for j, mu in enumerate(mus):
            data_points(ax, mu_pts[mu], "chi", j == 0, DSMC_LABEL + rf", $\mu={mu:g}$")
        ax.set_ylabel(r"$\chi = T_1/T_2$")
        ax.set_title(r"(b) temperature ratio $\chi$")
        ax.legend(loc="center right", fontsize=9)
    elif name == "2a":
        branch_plot(ax, th, th[f"eta1_mu{mu0:g}"], "-", r"$\eta_1^*$ theory")
        branch_plot(ax, th, th[f"N1_mu{mu0:g}"], "--", r"$N_1$ theory")
        _kinetic_line(ax, kin, "eta1", mu=mu0)
        _kinetic_line(ax, kin, "N1", mu=mu0, label=False)
        data_points(ax, mu_pts[mu0], "eta1", True, r"$\eta_1^*$ " + DSMC_LABEL)
        data_points(ax, mu_pts[mu0], "N1", False, r"$N_1$ " + DSMC_LABEL, marker="s")
        ax.set_ylabel(r"$\eta_1^*$, $N_1$")
        ax.set_title(rf"(a) $\eta_1^*$ and $N_1$ ($\mu={mu0:g}$)")
        ax.legend(loc="center right", fontsize=9)
    elif name == "2b":
        branch_plot(ax, th, th[f"M1_mu{mu0:g}"], "-", r"$M_1$ theory")
        _kinetic_line(ax, kin, "M1", mu=mu0)
        data_points(ax, mu_pts[mu0], "M1", True, r"$M_1$ " + DSMC_LABEL)
        ax.axhline(0, color="gray", lw=0.6)
        ax.set_ylabel(r"$M_1$")
        ax.set_title(rf"(b) $M_1$ ($\mu={mu0:g}$)")
        ax.legend(loc="lower right", fontsize=9)
    ax.set_xlabel(r"$a^2$")
    ax.set_xlim(th["a_c"] ** 2 - 0.17, th["a2"][-1] * 1.02)
    ax.grid(alpha=0.3)
    mark_thresholds(ax, th["a_th"], th["a_c"], boxed=True)


FIGURES = {"1a": "fig1a_gamma", "1b": "fig1b_chi", "2a": "fig2a_eta1_N1", "2b": "fig2b_M1"}


def _describe(system):
    r"""The system in the figures' note: ``$\alpha=\alpha_{12}=0.5$, $\omega=1$ (gk)`` for the seed."""
    ts = system.tracers
    model = system.model if isinstance(system.model, str) else getattr(system.model, "name", "custom")
    if all(t.alpha12 == system.alpha for t in ts):
        txt = rf"$\alpha=\alpha_{{12}}={system.alpha:g}$"
    else:
        txt = rf"$\alpha={system.alpha:g}$, $\alpha_{{12}}=" + ", ".join(f"{t.alpha12:g}" for t in ts) + "$"
    om = {t.size_ratio for t in ts}
    txt += (rf", $\omega={om.pop():g}$" if len(om) == 1 else
            r", $\omega=" + ", ".join(f"{t.size_ratio:g}" for t in ts) + "$")
    return txt + f" ({model})"


def plot_figures(th, pts, out, *, dsmc_label=DSMC_LABEL, system=None, kinetic=None):
    """Write one PNG per panel and a 2×2 overview ``figures.png``; returns the paths. ``system``:
    the system of ``th`` (default :data:`SEED`): its tracers' mass ratios and the note. ``kinetic``:
    kinetic-solver lines (:func:`load_kinetic_lines`) to draw, or None."""
    system = SEED if system is None else system
    mus = tuple(t.mass_ratio for t in system.tracers)
    out = pathlib.Path(out)
    note = (_describe(system) + r"; black: $\gamma>0$ branch, "
            r"blue: $\gamma<0$ continuation;" + "\nsymbols: " + dsmc_label)
    if kinetic:
        note += ("; red/orange: kinetic solver (same model, finite channels"
                 + (rf"; dotted: $\mu={mus[1]:g}$)" if len(mus) > 1 else ")"))
        kinetic = {name: [dict(p, label=KINETIC_LINES.get(name, (name,))[0]) for p in v] for name, v in kinetic.items()}
    paths = []
    for name, stem in FIGURES.items():
        fig = new_figure((5.2, 4.2))
        ax = fig.add_subplot()
        _panel(ax, name, th, pts, mus, kinetic)
        ax.set_title(f"Fig. {name[0]}" + ax.get_title())
        fig.text(0.5, 0.005, note, ha="center", va="bottom", fontsize=7, color="dimgray")
        fig.tight_layout(rect=(0, 0.05, 1, 1))
        p = out / f"{stem}.png"
        fig.savefig(p, dpi=130)
        paths.append(p)
    fig = new_figure((11, 8.6))
    axs = fig.subplots(2, 2)
    for ax, name in zip(axs.ravel(), FIGURES):
        _panel(ax, name, th, pts, mus, kinetic)
        ax.set_title(f"Fig. {name[0]}" + ax.get_title())
    fig.suptitle(("Seed paper Figs. 1 and 2: " if system == SEED else "Figs. 1 and 2 of the seed paper at ") + note,
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    p = out / "figures.png"
    fig.savefig(p, dpi=110)
    paths.append(p)
    return paths


def make_figures(out, *, dsmc=True, particles=5000, steps=4000, key=0, points=240, a_max=1.8,
                 cache=CACHE_FILE, progress=True, system=None, kinetic="cached",
                 kinetic_cache=KINETIC_CACHE_FILE):
    """The whole ``jaxcouette figures`` pipeline; returns the list of written paths. ``system``:
    the :class:`~jaxcouette.System` drawn (default :data:`SEED`; it needs tracer species and α;
    the cached DSMC data set, ``dsmc=False``, is the seed's). ``kinetic``: the kinetic-solver lines
    ``"cached"`` (the shipped set, drawn only for the seed's system), ``"run"`` (solved here for
    ``system``) or None."""
    from .metadata import run_metadata

    system = SEED if system is None else system
    if not system.tracers or system.alpha is None:
        raise ValueError("figures: the system needs the restitution alpha and tracer species (Figs. 1(b), 2)")
    mus = tuple(t.mass_ratio for t in system.tracers)
    cached = None if dsmc else load_cached_points(cache, system=system)  # of this system? (before any work)
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    _log(progress, f"[figures] theory: gas + impurity (mu = {', '.join(f'{m:g}' for m in mus)}) on {points} "
                   "shear rates ...")
    t0 = time.perf_counter()
    th = theory_curves(points=points, a_max=a_max, system=system)
    t_theory = time.perf_counter() - t0
    _log(progress, f"[figures]   a_th = {th['a_th']:.6f}, a_c = {th['a_c']:.6f} ({t_theory:.1f} s)")
    if dsmc:
        pts = run_dsmc_points(particles=particles, steps=steps, key=key, progress=progress, system=system)
        dsmc_settings = dict(source="run", particles=particles, steps=steps, key=key,
                             runs=[list(r) for r in DSMC_RUNS], seconds=pts[0]["seconds"] if pts else 0.0)
        label = f"{DSMC_LABEL}, {particles} particles/species, {steps} steps"
    else:
        pts, dsmc_settings = cached
        dsmc_settings = dict(dsmc_settings, source=str(cache))
        label = f"{DSMC_LABEL}, cached data set"
        _log(progress, f"[figures] DSMC: {len(pts)} cached points from {cache}")
    if kinetic not in ("cached", "run", None, "none"):
        raise ValueError(f"kinetic must be 'cached', 'run' or None, got {kinetic!r}")
    kin, kin_settings = None, None
    if kinetic == "run":
        kin, kin_settings = run_kinetic_lines(progress=progress, system=system)
        kin_settings = dict(kin_settings, source="run")
    elif kinetic == "cached" and system != SEED:
        _log(progress, "[figures] kinetic solver: the shipped lines are of the seed's system; none drawn "
                       "(--kinetic run solves this system)")
    elif kinetic == "cached":
        kin, kin_settings = load_kinetic_lines(kinetic_cache)
        kin_settings = dict(kin_settings, source=str(kinetic_cache))
        _log(progress, f"[figures] kinetic solver: {sum(len(v) for v in kin.values())} cached points from "
                       f"{kinetic_cache}")
    written = []
    write_theory_csv(th, out / "theory.csv")
    write_points_csv(pts, out / "dsmc.csv")
    written += [out / "theory.csv", out / "dsmc.csv"]
    if kin:
        write_points_csv([p for v in kin.values() for p in v], out / "kinetic.csv")
        written.append(out / "kinetic.csv")
    _log(progress, "[figures] plotting ...")
    written += plot_figures(th, pts, out, dsmc_label=label, system=system, kinetic=kin)
    ts = system.tracers
    meta = run_metadata(alpha=system.alpha, alpha12=ts[0].alpha12 if len({t.alpha12 for t in ts}) == 1 else
                        [t.alpha12 for t in ts], size_ratio=ts[0].size_ratio if len({t.size_ratio for t in ts}) == 1
                        else [t.size_ratio for t in ts], mass_ratios=list(mus), model=system.to_dict()["model"],
                        system=system.to_dict(), points=points, a_max=a_max, dsmc=dsmc_settings,
                        kinetic=kin_settings)
    meta.update(results=dict(z=th["z"], a_th=th["a_th"], a_c=th["a_c"], gamma_c=th["gamma_c"]),
                seconds_theory=t_theory, seconds_total=time.perf_counter() - t_start,
                files=[p.name for p in written])
    (out / "figures.json").write_text(json.dumps(meta, indent=2))
    written.append(out / "figures.json")
    _log(progress, f"[figures] wrote {len(written)} files to {out} in {meta['seconds_total']:.1f} s")
    return written


# ------------------------------------------------------------------------ sweep figures (examples)
def plot_gas_sweep(table, cp, path, *, title=""):
    """Three panels against a²: γ; η*, N, M, P_yy/p; κ*, φ* — theory of :func:`sweep.gas_table`
    (black γ > 0, blue γ < 0 continuation), a_th and a_c marked. Writes a PNG; returns its path."""
    fig = new_figure((13, 4))
    axs = fig.subplots(1, 3)
    th = dict(table)
    branch_plot(axs[0], th, th["gamma"], "-", None)
    axs[0].axhline(0, color="gray", lw=0.5)
    axs[0].set_ylabel(r"$\gamma$")
    axs[0].set_title("curvature " + title)
    for k, lab, c in (("eta", r"$\eta^*$", "C0"), ("N", r"$N$", "C1"), ("M", r"$M$", "C2"), ("Pyy", r"$P_{yy}/p$", "C3")):
        branch_plot(axs[1], th, th[k], "-", lab, color=c)
    axs[1].set_title(r"rheology (faded: $\gamma<0$ continuation)")
    for k, lab, c in (("kappa", r"$\kappa^*$", "C0"), ("phi", r"$\phi^*$", "C1")):
        branch_plot(axs[2], th, th[k], "-", lab, color=c)
    axs[2].set_title("heat flux")
    for ax in axs:
        ax.set_xlabel(r"$a^2$")
        ax.grid(alpha=0.3)
        mark_thresholds(ax, cp.a_th, cp.a_c)
    axs[1].legend(fontsize=9, loc="center right")
    axs[2].legend(fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return pathlib.Path(path)


def plot_impurity_sweep(table, cp, path, *, mass_ratios=MASS_RATIOS, title=""):
    """Seed Fig. 1(b) (χ vs a² for each mass ratio) and Fig. 2 (η1*, N1; M1 for the first mass
    ratio) from :func:`sweep.impurity_table` columns merged with the gas table; a_th, a_c marked."""
    fig = new_figure((14, 4.2))
    axs = fig.subplots(1, 3)
    th = dict(table)
    mu0 = mass_ratios[0]
    for mu, ls in zip(mass_ratios, ("-", "--", ":", "-.")):
        branch_plot(axs[0], th, th[f"chi_mu{mu:g}"], ls, rf"$\mu={mu:g}$")
    axs[0].set_ylabel(r"$\chi = T_1/T_2$")
    axs[0].set_title("Fig. 1(b): temperature ratio")
    axs[0].legend(loc="center right")
    branch_plot(axs[1], th, th[f"eta1_mu{mu0:g}"], "-", r"$\eta_1^*$")
    branch_plot(axs[1], th, th[f"N1_mu{mu0:g}"], "--", r"$N_1$")
    axs[1].set_title(rf"Fig. 2(a): $\eta_1^*$, $N_1$ ($\mu={mu0:g}$)")
    axs[1].legend()
    branch_plot(axs[2], th, th[f"M1_mu{mu0:g}"], "-", r"$M_1$")
    axs[2].axhline(0, color="gray", lw=0.5)
    axs[2].set_ylabel(r"$M_1$")
    axs[2].set_title(rf"Fig. 2(b): $M_1$ ($\mu={mu0:g}$)")
    for ax in axs:
        ax.set_xlabel(r"$a^2$")
        ax.grid(alpha=0.3)
        mark_thresholds(ax, cp.a_th, cp.a_c)
    fig.suptitle(title + r"; black: $\gamma>0$, blue: $\gamma<0$ continuation", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return pathlib.Path(path)
