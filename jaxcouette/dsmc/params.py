r"""The physical values of a DSMC run: a pytree of float64 arrays (dynamic, never compiled in).

:class:`Params` holds α, α12, μ, ω, the velocity and temperature of each wall, L, Δt (and the
Lees–Edwards shear rate and initial temperature). Changing any of them reuses the compiled program of the :class:`~.scene.Scene`.
Every field may carry a leading **ensemble axis** ``(E,)``: the members of an ensemble (different
wall speeds, lengths, time steps, ... of one scene) run side by side in one vmapped program, and
can be spread over devices. The impurity fields carry a trailing species axis ``(n_impurities,)``.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .._validate import check_real

__all__ = ["Params", "make_params", "check_params", "systems_of", "common_system", "physics_keywords", "SCALAR_FIELDS",
           "IMPURITY_FIELDS", "WALL_FIELDS", "wall_keywords", "reference_temperature"]

#: the per-wall fields (docs/theory.md §9.1; walls at y = -L/2 "lower" and y = +L/2 "upper")
WALL_FIELDS = ("wall_velocity_lower", "wall_velocity_upper", "wall_temperature_lower", "wall_temperature_upper")
SCALAR_FIELDS = ("alpha", "dt", "length") + WALL_FIELDS + ("shear_rate", "initial_temperature")
IMPURITY_FIELDS = ("alpha12", "mass_ratio", "size_ratio")


class Params(NamedTuple):
    """Physical values of a run (simulation units of docs/theory.md §9.1; a pytree).

    Attributes:
        alpha: gas restitution α in (0, 1].
        dt: time step Δt.
        length: plate separation L (walls) or box height (Lees–Edwards).
        wall_velocity_lower, wall_velocity_upper: x-velocities of the walls at y = -L/2 and
            y = +L/2 (walls; :func:`make_params` from ``wall_speed=U``: -U/2 and +U/2).
        wall_temperature_lower, wall_temperature_upper: temperatures of the two diffuse walls
            (walls; :func:`make_params` from ``wall_temperature=T``: both T). The initial gas
            has the linear profiles between the wall values.
        shear_rate: imposed du_x/dy (Lees–Edwards).
        initial_temperature: temperature of the initial Maxwellian (Lees–Edwards).
        alpha12, mass_ratio, size_ratio: α12, μ = m1/m2, ω = d1/d2 of each impurity species
            (trailing axis of length ``scene.n_impurities``).

    Scalar fields have the ensemble shape (``()`` or ``(E,)``), impurity fields that shape plus
    ``(n_impurities,)``. Build with :func:`make_params` (broadcasts and validates).
    """

    alpha: Any
    dt: Any
    length: Any
    wall_velocity_lower: Any
    wall_velocity_upper: Any
    wall_temperature_lower: Any
    wall_temperature_upper: Any
    shear_rate: Any
    initial_temperature: Any
    alpha12: Any
    mass_ratio: Any
    size_ratio: Any

    @property
    def ensemble_shape(self) -> tuple:
        return tuple(np.shape(self.alpha))

    @property
    def wall_speed(self):
        """Relative wall speed U_w = wall_velocity_upper - wall_velocity_lower (read-only)."""
        return self.wall_velocity_upper - self.wall_velocity_lower

    @property
    def wall_temperature(self):
        """Mean wall temperature (T_lower + T_upper)/2: the common T_w of symmetric walls (read-only)."""
        return (self.wall_temperature_lower + self.wall_temperature_upper) / 2

    @property
    def ensemble_size(self) -> int:
        """Number of members (1 for a single run)."""
        return int(np.prod(self.ensemble_shape, dtype=int))

    def member(self, i) -> "Params":
        """Member ``i`` of an ensemble (a single-run Params)."""
        if not self.ensemble_shape:
            raise ValueError("member() needs ensemble params (a leading ensemble axis)")
        return Params(*(np.asarray(v)[i] for v in self))

    def to_dict(self) -> dict:
        return {k: np.asarray(v).tolist() for k, v in self._asdict().items()}

    @staticmethod
    def from_dict(d: dict) -> "Params":
        """From :meth:`to_dict` (also of files written before the per-wall fields: their
        ``wall_speed``/``wall_temperature`` become the symmetric walls)."""
        return Params(**{k: np.asarray(v, dtype=np.float64) for k, v in _with_wall_fields(d).items()
                         if k in Params._fields})

    @staticmethod
    def stack(members) -> "Params":
        """An ensemble from single-run Params (all with the same number of impurity species)."""
        members = list(members)
        if not members:
            raise ValueError("stack needs at least one Params")
        return Params(*(np.stack([np.asarray(m[i], dtype=np.float64) for m in members])
                        for i in range(len(Params._fields))))


def _with_wall_fields(d: dict) -> dict:
    """``d`` (a mapping of Params fields) with the per-wall fields; a mapping of the older layout
    (``wall_speed``, ``wall_temperature``) gets the symmetric walls -U/2, +U/2, both at T (the
    arithmetic of :func:`make_params`, so the values are the same bits)."""
    d = dict(d)
    if "wall_velocity_lower" not in d and "wall_speed" in d:
        u = np.asarray(d.pop("wall_speed"), dtype=np.float64)
        d["wall_velocity_lower"], d["wall_velocity_upper"] = -(u / 2), u / 2
    if "wall_temperature_lower" not in d and "wall_temperature" in d:
        t = np.asarray(d.pop("wall_temperature"), dtype=np.float64)
        d["wall_temperature_lower"], d["wall_temperature_upper"] = t, t.copy()
    return d


_RANGES = {
    "alpha": dict(lo=0.0, hi=1.0, lo_open=True),
    "dt": dict(lo=0.0, lo_open=True),
    "length": dict(lo=0.0, lo_open=True),
    "wall_speed": dict(),
    "wall_temperature": dict(lo=0.0, lo_open=True),
    "wall_velocity_lower": dict(),
    "wall_velocity_upper": dict(),
    "wall_temperature_lower": dict(lo=0.0, lo_open=True),
    "wall_temperature_upper": dict(lo=0.0, lo_open=True),
    "shear_rate": dict(),
    "initial_temperature": dict(lo=0.0, lo_open=True),
    "alpha12": dict(lo=0.0, hi=1.0, lo_open=True),
    "mass_ratio": dict(lo=0.0, lo_open=True),
    "size_ratio": dict(lo=0.0, lo_open=True),
}


def wall_keywords(*, wall_speed=None, wall_temperature=1.0, wall_temperature_lower=None,
                  wall_temperature_upper=None, wall_velocity_lower=None, wall_velocity_upper=None) -> dict:
    """The four per-wall values from the keywords of every DSMC entry point (the agreed wall API):
    ``wall_speed=U`` puts the lower wall at -U/2 and the upper at +U/2, ``wall_temperature=T``
    both walls at T; ``wall_velocity_lower/upper`` and ``wall_temperature_lower/upper`` override
    one wall each. Giving both wall velocities makes ``wall_speed`` optional; if it is given as
    well it must equal upper - lower (ValueError naming both values). Temperatures > 0. Each
    value is a number or a 1-d sequence (ensemble members). Returns numpy float64 values (the
    defaults by the arithmetic -U/2, U/2, so symmetric walls are the same bits however given)."""
    check_real("wall_temperature", wall_temperature, **_RANGES["wall_temperature"])
    if wall_speed is not None:
        check_real("wall_speed", wall_speed)
    for k, v in (("wall_velocity_lower", wall_velocity_lower), ("wall_velocity_upper", wall_velocity_upper),
                 ("wall_temperature_lower", wall_temperature_lower),
                 ("wall_temperature_upper", wall_temperature_upper)):
        if v is not None:
            check_real(k, v, **_RANGES[k])
    f64 = lambda v: np.asarray(v, dtype=np.float64)  # noqa: E731
    if wall_speed is None and (wall_velocity_lower is None or wall_velocity_upper is None):
        raise ValueError("wall_speed: give the relative wall speed wall_speed=U (walls at -U/2, +U/2), or both "
                         "wall_velocity_lower and wall_velocity_upper")
    u = None if wall_speed is None else f64(wall_speed)
    lo = -(u / 2) if wall_velocity_lower is None else f64(wall_velocity_lower)
    up = u / 2 if wall_velocity_upper is None else f64(wall_velocity_upper)
    if u is not None and (wall_velocity_lower is not None or wall_velocity_upper is not None):
        try:
            rel = up - lo
            ok = np.allclose(rel, u, rtol=1e-12, atol=1e-12 * max(1.0, float(np.max(np.abs(u), initial=0.0))))
        except ValueError:  # shapes that do not broadcast: reported by make_params
            ok = True
        if not ok:
            raise ValueError(f"wall_speed = {np.asarray(u).tolist()} contradicts wall_velocity_upper - "
                             f"wall_velocity_lower = {np.asarray(up).tolist()} - {np.asarray(lo).tolist()} = "
                             f"{np.asarray(rel).tolist()}: give consistent values, or the two wall velocities alone")
    T = f64(wall_temperature)
    return dict(wall_velocity_lower=lo, wall_velocity_upper=up,
                wall_temperature_lower=T if wall_temperature_lower is None else f64(wall_temperature_lower),
                wall_temperature_upper=T if wall_temperature_upper is None else f64(wall_temperature_upper))


def reference_temperature(scene, params):
    """The temperature that sizes the event tables (host side, numpy; never a result): the initial
    temperature of a Lees–Edwards box, or for walls T* = max(T_lower, T_upper) + U_w²/48 — the
    temperature a Couette flow heats to, roughly (U_w = relative wall speed; the measured mean ν
    of Couette runs with U_w = 7…40 is 1.0–1.5× below ν(T*)). The one place of this estimate
    (collision operators and wall tables read it)."""
    if scene.lees_edwards:
        return np.asarray(params.initial_temperature, dtype=float)
    lo, up = np.asarray(params.wall_temperature_lower, dtype=float), np.asarray(params.wall_temperature_upper, dtype=float)
    du = np.asarray(params.wall_velocity_upper, dtype=float) - np.asarray(params.wall_velocity_lower, dtype=float)
    return np.maximum(lo, up) + du ** 2 / 48.0


def make_params(*, n_impurities, alpha, dt, length, wall_speed=None, wall_temperature=1.0,
                shear_rate=0.0, initial_temperature=1.0, alpha12=None, mass_ratio=None,
                size_ratio=1.0, wall_temperature_lower=None, wall_temperature_upper=None,
                wall_velocity_lower=None, wall_velocity_upper=None) -> Params:
    """Validated, broadcast :class:`Params` (numpy float64).

    Scalar fields are numbers or 1-d sequences (an ensemble; all non-scalar ones of one length).
    The walls: :func:`wall_keywords` (``wall_speed`` defaults to 0 when no wall velocity is
    given: walls at rest, as in a Lees–Edwards box, which has none). Impurity fields are one
    value per impurity species (a number applies to all), or arrays of shape
    ``(E, n_impurities)``; ``alpha12=None`` means α12 = α.
    """
    if wall_speed is None and wall_velocity_lower is None and wall_velocity_upper is None:
        wall_speed = 0.0
    vals = dict(alpha=alpha, dt=dt, length=length)
    vals.update(wall_keywords(wall_speed=wall_speed, wall_temperature=wall_temperature,
                              wall_temperature_lower=wall_temperature_lower,
                              wall_temperature_upper=wall_temperature_upper,
                              wall_velocity_lower=wall_velocity_lower, wall_velocity_upper=wall_velocity_upper))
    vals.update(shear_rate=shear_rate, initial_temperature=initial_temperature)
    for k, v in vals.items():
        check_real(k, v, **_RANGES[k])
    arrs = {k: np.asarray(v, dtype=np.float64) for k, v in vals.items()}
    shapes = {k: a.shape for k, a in arrs.items() if a.ndim}
    if any(len(s) > 1 for s in shapes.values()):
        bad = next(k for k, s in shapes.items() if len(s) > 1)
        raise ValueError(f"{bad} must be a number or a 1-d sequence (an ensemble), got shape {shapes[bad]}")
    lengths = {s[0] for s in shapes.values()}
    if len(lengths) > 1:
        raise ValueError(f"ensemble fields must have one length, got {dict(shapes)}")
    ens = (lengths.pop(),) if lengths else ()
    out = {k: np.broadcast_to(a, ens).copy() for k, a in arrs.items()}
    T = int(n_impurities)
    if T == 0:
        if mass_ratio is not None and np.size(mass_ratio):
            raise ValueError("mass_ratio given but the scene has no impurity species")
        for k in IMPURITY_FIELDS:
            out[k] = np.zeros(ens + (0,))
        return Params(**out)
    if mass_ratio is None:
        raise ValueError("mass_ratio is required for a scene with impurity species")
    imp = dict(mass_ratio=mass_ratio, size_ratio=size_ratio,
               alpha12=out["alpha"][..., None] if alpha12 is None else alpha12)
    for k, v in imp.items():
        check_real(k, v, **_RANGES[k])
        a = np.asarray(v, dtype=np.float64)
        if a.ndim and a.shape[-1] not in (1, T):
            raise ValueError(f"{k} must have one value per impurity species ({T}), got shape {a.shape}")
        try:
            out[k] = np.broadcast_to(a, ens + (T,)).copy()
        except ValueError:
            raise ValueError(f"{k} of shape {a.shape} does not broadcast to (ensemble, species) "
                             f"= {ens + (T,)}") from None
    return Params(**out)


def check_params(scene, params: Params) -> Params:
    """Check ``params`` against ``scene`` (shapes, ranges, drag) and return numpy float64 params."""
    if not isinstance(params, Params):
        raise ValueError(f"params must be a dsmc.Params, got {type(params).__name__}")
    p = Params(*(np.asarray(v, dtype=np.float64) for v in params))
    ens = p.ensemble_shape
    if len(ens) > 1:
        raise ValueError(f"params may have at most one ensemble axis, got shape {ens}")
    for k in SCALAR_FIELDS:
        if getattr(p, k).shape != ens:
            raise ValueError(f"params.{k} has shape {getattr(p, k).shape}, expected the ensemble shape {ens}")
        check_real(k, getattr(p, k), **_RANGES[k])
    for k in IMPURITY_FIELDS:
        want = ens + (scene.n_impurities,)
        if getattr(p, k).shape != want:
            raise ValueError(f"params.{k} has shape {getattr(p, k).shape}, expected {want} "
                             f"(ensemble, impurity species)")
        check_real(k, getattr(p, k), **_RANGES[k])
    if getattr(scene, "hcs", False) and np.any(p.shear_rate != 0.0):
        raise ValueError(f"params.shear_rate must be 0 in a homogeneous-cooling scene (Scene.hcs), got "
                         f"{p.shear_rate.tolist()}")
    if not scene.drag and scene.collisions == "bgk":
        model = scene.collision_model
        no_imp_drag = getattr(model, "rho", None) == 1.0 and np.all(p.alpha12 == 1.0)
        if np.any(p.alpha < 1.0) or (scene.n_impurities and not no_imp_drag):
            raise ValueError("scene.drag is False, but alpha < 1 or the impurity has a drag "
                             "(alpha12 < 1 or a non-'gk' model): the run would miss the inelastic cooling")
    return p


def systems_of(scene, params) -> tuple:
    """The :class:`~jaxcouette.system.System` of every member (a 1-tuple for a single run): the
    scene's canonical model and tracer layout with the members' α, μ, ω, α12."""
    from ..system import System, Tracer

    p = Params(*(np.asarray(v, dtype=np.float64) for v in params))
    lead = p.ensemble_shape
    E = lead[0] if lead else 1
    out = []
    for i in range(E):
        q = p.member(i) if lead else p
        tr = tuple(Tracer(float(q.mass_ratio[j]), float(q.size_ratio[j]), float(q.alpha12[j]))
                   for j in range(scene.n_impurities))
        out.append(System(alpha=float(q.alpha), model=scene.model, tracers=tr,
                          scalar_tracer=bool(scene.scalar_tracer)))
    return tuple(out)


def common_system(systems, what="the ensemble members"):
    """The one system of ``systems``; ValueError naming what differs when they are not all equal."""
    systems = tuple(systems)
    first = systems[0]
    for i, s in enumerate(systems[1:], 1):
        diff = first.differences(s)
        if diff:
            raise ValueError(f"{what} are different physical systems: [0] and [{i}] differ in "
                             f"{'; '.join(diff)} (use .systems, or select members/runs of one system)")
    return first


def physics_keywords(system, alpha, model, mass_ratio, size_ratio, alpha12):
    """(alpha, model, mass_ratio, size_ratio, alpha12) of a DSMC entry point from the keywords
    (None: the default, ``model="gk"``, ``size_ratio=1``) or from a
    :class:`~jaxcouette.system.System` by the package's one rule (:func:`jaxcouette.system.resolve`:
    a keyword given as well must equal the system's value, else ValueError naming both)."""
    from ..system import resolve

    kw = resolve(system, "the DSMC", require=("alpha",), alpha=alpha, model=model, mass_ratio=mass_ratio,
                 size_ratio=size_ratio, alpha12=alpha12)
    if kw["alpha"] is None:
        raise ValueError("alpha: give the gas restitution alpha in (0, 1] (or system=System(...))")
    return kw["alpha"], kw["model"], kw["mass_ratio"], kw["size_ratio"], kw["alpha12"]
