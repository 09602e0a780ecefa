r"""The result of a kinetic solve (:class:`KineticResult`): bulk fields with the names of
:class:`jaxcouette.dsmc.Measurement`, profiles across the channel, velocity distributions at any
plane, the system and the settings; CSV/JSON output with :func:`jaxcouette.metadata.run_metadata`.
"""
from __future__ import annotations

import csv
import dataclasses
import json
import pathlib
from typing import Any

import numpy as np

from ..metadata import jsonable, run_metadata
from .reduce import GAS_FIELDS, IMPURITY_FIELDS

__all__ = ["KineticResult", "PROFILE_COLUMNS", "TRACER_PROFILE_COLUMNS", "GEOMETRY_FIELDS"]

#: gas profile columns (per cell): y, s and the moments (pressure tensor and heat flux with m2 = 1)
PROFILE_COLUMNS = ("y", "s", "n", "ux", "uy", "T", "Pxx", "Pyy", "Pzz", "Pxy", "qx", "qy")
#: tracer profile columns, per species (density relative to the species' mean density)
TRACER_PROFILE_COLUMNS = ("n1", "ux1", "uy1", "T1", "Pxx1", "Pyy1", "Pzz1", "Pxy1", "qx1", "qy1", "chi_local")
_CHECKS = ("p_spread", "du_max", "n_ratio_spread", "chi_spread")
#: bulk-fit geometry: ∂_sT2 at s = 0 and the walls' positions in s (for the Couette class)
GEOMETRY_FIELDS = ("T_slope", "s_lower", "s_upper")
_MOMENTS = ("n", "ux", "uy", "T", "Pxx", "Pyy", "Pzz", "Pxy", "qx", "qy")


def _field_names():
    return tuple(f for k in GAS_FIELDS + IMPURITY_FIELDS for f in (k, k + "_err"))


@dataclasses.dataclass(frozen=True)
class KineticResult:
    r"""Steady state of the kinetic model in the channel (one entry per ensemble member).

    Bulk fields (docs/theory.md §9.3 reduction, exactly the DSMC's): gas ``a, gamma, eta, N, M,
    Pyy, kappa, phi``; tracers ``chi, eta1, N1, M1, Pyy1, kappa1, phi1`` (member shape + (species,);
    no species axis for a tracer given as a number; species axis of length 0 without tracers).
    ``<name>_err``: **discretisation-error estimate** from the grid study (the same solve on a
    grid coarser by ``discretisation.refine``, Richardson for second order; NaN when the solve
    was made with ``error_estimate=False``) — not a statistical error: the solution has no noise.
    Checks as the DSMC's: ``p_spread``, ``du_max``, ``n_ratio_spread``, ``chi_spread``.

    ``profiles``: per cell (last axis) the gas columns :data:`PROFILE_COLUMNS` and the tracer
    columns :data:`TRACER_PROFILE_COLUMNS` (species axis before the cells); ``system``
    (:class:`~jaxcouette.system.System`); ``discretisation``; ``walls``, ``length``, ``design``
    (velocity-grid ranges) per member; ``info`` (iterations, residuals, seconds); the steady states
    and grids (for :meth:`distribution`, :meth:`marginal`).
    """

    fields: dict
    profiles: dict
    system: Any
    discretisation: Any
    ensemble: bool
    walls: dict
    length: Any
    design: Any
    info: dict
    settings: dict
    states: Any = None
    grids: Any = None

    # ------------------------------------------------------------------ construction
    @staticmethod
    def build(sol, errs, system, phys, design, disc, ensemble, y, info, settings):
        scalar_tracer = system.scalar_tracer
        f = {}
        for k in GAS_FIELDS + IMPURITY_FIELDS + _CHECKS + GEOMETRY_FIELDS:
            v = np.asarray(sol.fields[k], dtype=float) if k in sol.fields else np.zeros((phys.alpha.shape[0], 0))
            f[k] = v
            if k in GAS_FIELDS + IMPURITY_FIELDS:
                e = np.asarray(errs[k], dtype=float) if (errs is not None and k in errs) else np.full(v.shape, np.nan)
                f[k + "_err"] = e
        if scalar_tracer:
            for k in IMPURITY_FIELDS + _CHECKS[1:]:
                f[k] = f[k][..., 0]
                if k + "_err" in f:
                    f[k + "_err"] = f[k + "_err"][..., 0]
        g = sol.gas
        prof = {"y": np.asarray(y), "s": np.asarray(_s_profiles(y, g))}
        for k in _MOMENTS:
            prof[k] = np.asarray(getattr(g, k))
        if sol.tracers is not None:
            t = sol.tracers
            for k, col in zip(_MOMENTS, TRACER_PROFILE_COLUMNS[:-1]):
                prof[col] = np.asarray(getattr(t, k))
            prof["chi_local"] = prof["T1"] / prof["T"][:, None, :]
        walls = {"u_lower": np.asarray(phys.u_walls)[:, 0], "u_upper": np.asarray(phys.u_walls)[:, 1],
                 "T_lower": np.asarray(phys.T_walls)[:, 0], "T_upper": np.asarray(phys.T_walls)[:, 1]}
        states = (np.asarray(sol.X), None if sol.X1 is None else np.asarray(sol.X1))
        grids = {k: np.asarray(getattr(sol.grids, k)) for k in ("vx", "wx", "vy", "wy")}  # (E, 1 + S, n)
        grids["mass"] = np.concatenate([np.ones((phys.alpha.shape[0], 1)), np.asarray(phys.mass_ratio, float)], 1)
        grids["alpha"] = np.asarray(phys.alpha)
        return KineticResult(fields=f, profiles=prof, system=system, discretisation=disc, ensemble=ensemble,
                             walls=walls, length=np.asarray(phys.length), design=jsonable(design._asdict()),
                             info=info, settings=settings, states=states, grids=grids)

    # ------------------------------------------------------------------ field access
    def __getattr__(self, name):
        f = object.__getattribute__(self, "fields")
        if name in f:
            v = f[name]
            return v if object.__getattribute__(self, "ensemble") else v[0]
        raise AttributeError(f"KineticResult has no field {name!r}")

    @property
    def field_names(self):
        return _field_names() + _CHECKS + GEOMETRY_FIELDS

    def couette_class(self):
        """The Couette class code of every member (:func:`jaxcouette.couette_classes.classify_couette`,
        from the bulk fit's γ and ∂_sT2 at s = 0 and the wall positions in s; γ = 0 and ∂_sT2 = 0 are
        decided at 1e-4 of their natural scales, a² and T at the centre)."""
        from ..couette_classes import classify_couette

        f = self.fields
        T0 = np.asarray(self.profiles["T"])[:, self.profiles["T"].shape[1] // 2]
        out = classify_couette(f["gamma"], slope=f["T_slope"], s_lower=f["s_lower"], s_upper=f["s_upper"],
                               gamma_tol=1e-4 * np.asarray(f["a"]) ** 2, slope_tol=1e-4 * np.sqrt(T0))
        out = np.asarray(out)
        return out if self.ensemble else out[0]

    @property
    def members(self) -> int:
        return int(np.shape(self.fields["a"])[0])

    def member_index(self, member):
        """The member index for ``member`` (None for a single channel)."""
        if self.ensemble:
            if member is None:
                raise ValueError(f"member: this result has {self.members} ensemble members; pass member=<index>")
            m = int(member)
            if not -self.members <= m < self.members:
                raise ValueError(f"member index {member} out of range for {self.members} members")
            return m % self.members
        return 0

    def profile(self, member=None) -> dict:
        """The profile columns of one member (cells on the last axis)."""
        i = self.member_index(member)
        return {k: np.asarray(v)[i] for k, v in self.profiles.items()}

    # ------------------------------------------------------------------ distributions
    def velocity_grid_of(self, species, i):
        """(grid, mass) of species index ``species`` (0: gas) of member index ``i``: the grid as a
        dict of numpy arrays ``vx, wx`` and the positive half ``vy, wy``."""
        g = {k: self.grids[k][i, species] for k in ("vx", "wx", "vy", "wy")}
        return g, float(self.grids["mass"][i, species])

    def species_index(self, tracer):
        """0 for the gas (``tracer=None``), 1 + the tracer's index otherwise (index or mass ratio)."""
        return 0 if tracer is None else 1 + self.system.tracer_index(tracer)

    def distribution(self, y, *, tracer=None, member=None) -> dict:
        r"""The Chu-reduced distributions g = ∫f dv_z and h = ∫v_z² f dv_z at the plane ``y``
        (linear interpolation between the two nearest cell centres), on the full velocity grid:
        ``{"vx" (Nx,), "vy" (Ny,), "wx", "wy", "g" (Ny, Nx), "h", "n", "ux", "uy", "T", "mass", "y"}``
        (n, u, T: moments of the interpolated g, h). ``tracer``: None for the gas, else a tracer
        index or mass ratio."""
        i = self.member_index(member)
        s = self.species_index(tracer)
        L = float(np.asarray(self.length)[i])
        yv = float(y)
        if not -L / 2 <= yv <= L / 2:
            raise ValueError(f"y must lie in [-L/2, L/2] = [{-L / 2:g}, {L / 2:g}], got {y!r}")
        X = np.asarray(self.states[0][i] if s == 0 else self.states[1][i, s - 1])
        grid, mass = self.velocity_grid_of(s, i)
        yc = np.asarray(self.profiles["y"])[i]
        K = yc.size
        t = np.clip((yv - yc[0]) / (yc[1] - yc[0]), 0.0, K - 1.0)
        c0 = int(min(np.floor(t), K - 2))
        w1 = t - c0
        full = full_grid(X)  # (2q, K, Ny, Nx) physical cells, v_y ascending
        g = (1 - w1) * full[0, c0] + w1 * full[0, c0 + 1]
        h = (1 - w1) * full[1, c0] + w1 * full[1, c0 + 1]
        vy, wy = grid["vy"], grid["wy"]
        full_vy = np.concatenate([-vy[::-1], vy])
        full_wy = np.concatenate([wy[::-1], wy])
        mo = plane_moments(g, h, grid["vx"], grid["wx"], full_vy, full_wy, mass)
        return dict(y=yv, vx=grid["vx"], vy=full_vy, wx=grid["wx"], wy=full_wy, g=g, h=h, mass=mass, **mo)

    def marginal(self, y, *, component="x", tracer=None, member=None):
        r"""The reduced velocity marginal at the plane ``y``: ``(c, φ)`` with c = (v_i − u_i)/(T/m)^{1/2}
        at the grid nodes and φ(c) = (T/m)^{1/2} ∫ g dv_j / n (∫φ dc = 1) — what
        :func:`jaxcouette.velocity_marginal` gives for the bulk theory (components "x" and "y";
        the z-dependence is integrated out by the Chu reduction)."""
        d = self.distribution(y, tracer=tracer, member=member)
        th = np.sqrt(d["T"] / d["mass"])
        if component == "x":
            c = (d["vx"] - d["ux"]) / th
            phi = th * (d["wy"] @ d["g"]) / d["n"]
        elif component == "y":
            c = (d["vy"] - d["uy"]) / th
            phi = th * (d["g"] @ d["wx"]) / d["n"]
        else:
            raise ValueError(f"component must be 'x' or 'y' (the solver integrates v_z out), got {component!r}")
        return c, phi

    # ------------------------------------------------------------------ theory
    def theory(self, member=None):
        """The bulk theory (``System.theory``) at the solver's measured a: (GasSolution,
        ImpuritySolution or None) — the comparison of docs/theory.md §9.3.6."""
        i = self.member_index(member)
        return self.system.theory(float(np.asarray(self.fields["a"])[i]))

    # ------------------------------------------------------------------ output
    def rows(self) -> list:
        """Flat rows (one per member) for CSV/JSON: every bulk field (impurity fields suffixed by the
        species index when there are several species), the walls and the length."""
        out = []
        S = self.system.n_tracers
        for i in range(self.members):
            r = {"length": float(np.asarray(self.length)[i])}
            r.update({k: float(v[i]) for k, v in self.walls.items()})
            for k in self.field_names:
                v = np.asarray(self.fields[k], dtype=float)[i]
                if v.ndim == 0:
                    r[k] = float(v)
                else:
                    for j in range(v.shape[0]):
                        r[k if S == 1 else f"{k}_{j}"] = float(v[j])
            r["iterations"] = int(np.asarray(self.info["iterations"])[i])
            out.append(r)
        return out

    def to_dict(self) -> dict:
        """JSON-able: bulk fields, profiles, system, discretisation, walls, design, info, settings."""
        return jsonable({"fields": self.fields, "profiles": self.profiles, "system": self.system.to_dict(),
                         "discretisation": self.discretisation.to_dict(), "walls": self.walls,
                         "length": self.length, "design": self.design, "info": self.info,
                         "settings": self.settings, "ensemble": self.ensemble})

    def save(self, prefix, *, distributions=()) -> list:
        """Write ``<prefix>.json`` (everything of :meth:`to_dict` + :func:`~jaxcouette.metadata.run_metadata`),
        ``<prefix>_bulk.csv`` (:meth:`rows`), ``<prefix>_profiles.csv`` (member, cell columns) and, for
        every plane y in ``distributions``, ``<prefix>_distribution_y<y>.csv`` (gas and tracers of every
        member: v_x, v_y, g, h). Returns the paths."""
        prefix = pathlib.Path(prefix)
        prefix.parent.mkdir(parents=True, exist_ok=True)
        paths = []
        meta = run_metadata(solver="jaxcouette.kinetic", system=self.system.to_dict(),
                            discretisation=self.discretisation.to_dict(), walls=jsonable(self.walls),
                            length=jsonable(self.length), **self.settings)
        p = prefix.with_name(prefix.name + ".json")
        p.write_text(json.dumps(dict(self.to_dict(), metadata=meta), indent=1))
        paths.append(p)
        rows = self.rows()
        p = prefix.with_name(prefix.name + "_bulk.csv")
        _write_csv(p, rows)
        paths.append(p)
        prows = []
        S = self.system.n_tracers
        for i in range(self.members):
            pr = self.profile(i if self.ensemble else None)
            for c in range(pr["y"].size):
                r = {"member": i, "cell": c}
                r.update({k: float(pr[k][c]) for k in PROFILE_COLUMNS})
                for k in TRACER_PROFILE_COLUMNS:
                    if k in pr:
                        for j in range(S):
                            r[k if S == 1 else f"{k}_{j}"] = float(pr[k][j, c])
                prows.append(r)
        p = prefix.with_name(prefix.name + "_profiles.csv")
        _write_csv(p, prows)
        paths.append(p)
        for y in distributions:
            drows = []
            for i in range(self.members):
                for s in [None] + list(range(S)):
                    d = self.distribution(y, tracer=s, member=i if self.ensemble else None)
                    for a, vy in enumerate(d["vy"]):
                        for b, vx in enumerate(d["vx"]):
                            drows.append({"member": i, "species": "gas" if s is None else s, "vx": float(vx), "vy": float(vy),
                                          "g": float(d["g"][a, b]), "h": float(d["h"][a, b])})
            p = prefix.with_name(prefix.name + f"_distribution_y{float(y):g}.csv")
            _write_csv(p, drows)
            paths.append(p)
        return paths

    def table(self, *, theory=True) -> str:
        """A printable table of the bulk fields with their discretisation-error estimates, beside
        the bulk theory at the measured a (``theory=False``: without that column)."""
        lines = []
        for i in range(self.members):
            g, imp = self.theory(i if self.ensemble else None) if theory else (None, None)
            w = {k: float(v[i]) for k, v in self.walls.items()}
            lines.append(f"member {i}: L = {float(np.asarray(self.length)[i]):g}, walls u = ({w['u_lower']:g}, "
                         f"{w['u_upper']:g}), T = ({w['T_lower']:g}, {w['T_upper']:g}); "
                         f"{int(np.asarray(self.info['iterations'])[i])} sweeps")
            lines.append(f"  {'field':8s} {'solver':>12s} {'disc. err':>10s}" + (f" {'theory(a)':>12s}" if theory else ""))
            for k in GAS_FIELDS:
                v, e = float(self.fields[k][i]), float(self.fields[k + "_err"][i])
                th = "" if g is None else f" {(float(np.asarray(getattr(g, k))) if k != 'a' else v):12.6g}"
                lines.append(f"  {k:8s} {v:12.6g} {e:10.2g}{th}")
            for j in range(self.system.n_tracers):
                for k in IMPURITY_FIELDS:
                    v = np.asarray(self.fields[k])[i]
                    e = np.asarray(self.fields[k + "_err"])[i]
                    v, e = (float(v), float(e)) if v.ndim == 0 else (float(v[j]), float(e[j]))
                    th = ""
                    if imp is not None:
                        tv = np.asarray(getattr(imp, k))
                        th = f" {float(tv) if tv.ndim == 0 else float(tv[j]):12.6g}"
                    lines.append(f"  {k + (f'[{j}]' if self.system.n_tracers > 1 else ''):8s} {v:12.6g} {e:10.2g}{th}")
        return "\n".join(lines)


def _s_profiles(y, g):
    """s(y) of every member (numpy; the trapezoid rule of :func:`~.reduce.scaled_coordinate`)."""
    y, n, T = (np.asarray(a) for a in (y, g.n, g.T))
    nu = n * np.sqrt(np.maximum(T, 0.0))
    s = np.concatenate([np.zeros((y.shape[0], 1)), np.cumsum(0.5 * (nu[:, 1:] + nu[:, :-1]) * np.diff(y, axis=1), 1)], 1)
    K = y.shape[1]
    s0 = s[:, K // 2] if K % 2 else 0.5 * (s[:, K // 2 - 1] + s[:, K // 2])
    return s - s0[:, None]


def full_grid(X):
    """(g, h) of an upwind-frame state (2, 2, K, Nh, Nx) on physical cells with v_y ascending:
    (2, K, 2 Nh, Nx) (numpy)."""
    X = np.asarray(X)
    plus, minus = X[:, 0], X[:, 1][:, ::-1]
    return np.concatenate([minus[:, :, ::-1], plus], axis=2)


def plane_moments(g, h, vx, wx, vy, wy, mass):
    """n, u_x, u_y, T of distributions g, h (Ny, Nx) on a full grid (numpy)."""
    W = wy[:, None] * wx[None, :]
    n = np.sum(W * g)
    ux = np.sum(W * vx[None, :] * g) / n
    uy = np.sum(W * vy[:, None] * g) / n
    e = np.sum(W * ((vx[None, :] - ux) ** 2 + (vy[:, None] - uy) ** 2) * g) + np.sum(W * h)
    return dict(n=float(n), ux=float(ux), uy=float(uy), T=float(mass * e / (3.0 * n)))


def _write_csv(path, rows):
    if not rows:
        path.write_text("")
        return
    cols = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow(r)
