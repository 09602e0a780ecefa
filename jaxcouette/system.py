r"""One description of the physical system that the theory, the DSMC and the fit share.

A :class:`System` is the gas (restitution α, or z = ζ/ν directly, and the collision-frequency
``model``) and its tracer species (:class:`Tracer`: μ = m1/m2, ω = d1/d2, α12; docs/theory.md §1.2, §2,
§7). It is a frozen, hashable value with a lossless JSON form (:meth:`System.to_dict`); its model is
canonical (:func:`jaxcouette.models.canonical_model`), so equal physics is one value:
``System.of(alpha=0.5, model=jc.GK) == System.of(alpha=0.5, model="gk")``.

Shapes follow the numpy rule. ``mass_ratio=2.0`` (a number) is *one* tracer whose impurity values
are scalars; ``mass_ratio=(2.0, 0.5)`` (a sequence) is two tracer species, one value each (tracers
never act on the gas, so species are independent: the simulator's counterpart of the theory's batch
over mass ratios). :meth:`System.theory` returns the theory in those shapes, and
``dsmc.run_couette(system=s, ...)`` measures in the same shapes (ensemble members add a leading
axis).

**One rule** beside ``system=`` (every entry point: theory, distribution, sweep, DSMC, CLI's
``--system``; :func:`resolve`): a keyword that is also given must equal the system's value (then
it is fine), else ``ValueError`` naming both values; keywords not given come from the system.

Who carries it: a DSMC :class:`~jaxcouette.dsmc.Scene` holds the canonical model and the tracer
layout (static), its :class:`~jaxcouette.dsmc.Params` the values; ``SimulationResult.system`` and
``Measurement.system`` give it back (``.systems``: one per ensemble member), and
``fit.FitData.from_measurements`` checks it before data of several runs are fitted together and
carries it into the fit (``FitData.system``), so a fit needs no keyword the runs already fixed.
The theory at a system is :func:`jaxcouette.theory_at` (:meth:`System.theory`).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Optional, Tuple

import numpy as np

from .models import canonical_model, get_model, model_from_dict, model_to_dict

__all__ = ["Tracer", "System", "KEYWORD_DEFAULTS", "resolve", "with_species_axis", "register_theory"]


def _real(name, v, lo=None, hi=None, lo_open=True):
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {v!r}") from None
    bad = not math.isfinite(x) or (lo is not None and (x <= lo if lo_open else x < lo)) or (hi is not None and x > hi)
    if bad:
        rng = f"({lo}, {hi}]" if hi is not None else (f"({lo}, inf)" if lo_open else f"[{lo}, inf)")
        raise ValueError(f"{name} must lie in {rng}, got {v!r}")
    return x


@dataclasses.dataclass(frozen=True)
class Tracer:
    """One tracer species: ``mass_ratio`` μ = m1/m2 > 0, ``size_ratio`` ω = d1/d2 > 0, ``alpha12``
    α12 in (0, 1] (``None``: α12 = α of the gas; resolved by :class:`System` when α is known)."""

    mass_ratio: float
    size_ratio: float = 1.0
    alpha12: Optional[float] = None

    def __post_init__(self):
        object.__setattr__(self, "mass_ratio", _real("mass_ratio", self.mass_ratio, 0.0))
        object.__setattr__(self, "size_ratio", _real("size_ratio", self.size_ratio, 0.0))
        if self.alpha12 is not None:
            object.__setattr__(self, "alpha12", _real("alpha12", self.alpha12, 0.0, 1.0))


@dataclasses.dataclass(frozen=True)
class System:
    """The physical system: gas (``alpha`` or ``z``, ``model``) + tracer species (see the module).

    Attributes:
        alpha: gas restitution α in (0, 1] (None when ``z`` is given instead).
        z: ζ/ν ≥ 0 (None when ``alpha`` is given; then z = model.z(α)).
        model: canonical collision model (preset name, CollisionModel or CustomModel).
        tracers: tuple of :class:`Tracer` (empty: gas only).
        scalar_tracer: one tracer given as a number: impurity values are scalars.
    """

    alpha: Optional[float] = None
    z: Optional[float] = None
    model: Any = "gk"
    tracers: Tuple[Tracer, ...] = ()
    scalar_tracer: bool = False

    def __post_init__(self):
        if (self.alpha is None) == (self.z is None):
            raise ValueError("give exactly one of alpha (restitution, in (0, 1]) or z (= zeta/nu >= 0)")
        if self.alpha is not None:
            object.__setattr__(self, "alpha", _real("alpha", self.alpha, 0.0, 1.0))
        else:
            object.__setattr__(self, "z", _real("z", self.z, 0.0, lo_open=False))
        object.__setattr__(self, "model", canonical_model(self.model))
        tr = []
        for t in self.tracers:
            t = t if isinstance(t, Tracer) else (Tracer(**t) if isinstance(t, dict) else Tracer(*t))
            if t.alpha12 is None and self.alpha is not None:
                t = dataclasses.replace(t, alpha12=self.alpha)  # alpha12 = alpha: one representation
            tr.append(t)
        object.__setattr__(self, "tracers", tuple(tr))
        if not isinstance(self.scalar_tracer, bool):
            raise ValueError(f"scalar_tracer must be True or False, got {self.scalar_tracer!r}")
        if self.scalar_tracer and len(self.tracers) != 1:
            raise ValueError(f"scalar_tracer needs exactly one tracer, got {len(self.tracers)}")

    # ------------------------------------------------------------------ construction
    @staticmethod
    def of(*, alpha=None, z=None, model="gk", mass_ratio=None, size_ratio=1.0, alpha12=None) -> "System":
        """The system of the package's keyword dialect: ``mass_ratio`` None (gas only), a number
        (one tracer, scalar values) or a sequence (one species each); ``size_ratio`` and ``alpha12``
        a number (all species) or one per species (``alpha12=None``: α12 = α)."""
        if mass_ratio is None:  # impurity settings without an impurity are ignored (package rule)
            return System(alpha=alpha, z=z, model=model)
        mu = np.asarray(mass_ratio, dtype=float)
        if mu.ndim > 1:
            raise ValueError(f"mass_ratio must be a number or a 1-d sequence (one per tracer species), "
                             f"got shape {mu.shape}")
        mus = np.atleast_1d(mu)
        T = mus.size
        if T == 0:
            raise ValueError("mass_ratio: an empty sequence (give None for a gas without tracers)")

        def per(name, v):
            if v is None:
                return [None] * T
            a = np.asarray(v, dtype=float)
            if a.ndim > 1 or (a.ndim == 1 and a.size not in (1, T)):
                raise ValueError(f"{name} must be a number or one value per tracer species ({T}), got shape {a.shape}")
            return [float(x) for x in np.broadcast_to(a, (T,))]

        om, a12 = per("size_ratio", size_ratio), per("alpha12", alpha12)
        tr = tuple(Tracer(float(m), o, x) for m, o, x in zip(mus, om, a12))
        return System(alpha=alpha, z=z, model=model, tracers=tr, scalar_tracer=mu.ndim == 0)

    # ------------------------------------------------------------------ views
    @property
    def n_tracers(self) -> int:
        return len(self.tracers)

    @property
    def collision_model(self):
        """The model object (preset or custom)."""
        return get_model(self.model)

    @property
    def z_value(self) -> float:
        """z = ζ/ν of the gas (from α through the model when α is given)."""
        return float(self.z) if self.z is not None else float(self.collision_model.z(self.alpha))

    def _per_species(self, name):
        vals = tuple(getattr(t, name) for t in self.tracers)
        return vals[0] if self.scalar_tracer else vals

    @property
    def mass_ratio(self):
        """μ per species: a float for a scalar tracer, a tuple otherwise (None without tracers)."""
        return self._per_species("mass_ratio") if self.tracers else None

    @property
    def size_ratio(self):
        return self._per_species("size_ratio") if self.tracers else None

    @property
    def alpha12(self):
        return self._per_species("alpha12") if self.tracers else None

    def kwargs(self, *, impurity=True) -> dict:
        """The keyword dialect of this system (``alpha`` or ``z``, ``model``, and with tracers
        ``mass_ratio``, ``size_ratio``, ``alpha12``): what ``solve_impurity``, ``dsmc.couette`` or
        ``fit.fit_restitution`` take."""
        d = {"alpha": self.alpha} if self.alpha is not None else {"z": self.z}
        d["model"] = self.model
        if impurity and self.tracers:
            d.update(mass_ratio=self.mass_ratio, size_ratio=self.size_ratio, alpha12=self.alpha12)
        return d

    def tracer_index(self, tracer) -> int:
        """Index of a tracer species given by index (int) or by mass ratio (float)."""
        T = self.n_tracers
        if T == 0:
            raise ValueError("tracer: the system has no tracer species")
        if isinstance(tracer, (int, np.integer)) and not isinstance(tracer, bool):
            if not -T <= int(tracer) < T:
                raise ValueError(f"tracer index {tracer} out of range for {T} tracer species")
            return int(tracer) % T
        mu = _real("tracer", tracer, 0.0)
        mus = [t.mass_ratio for t in self.tracers]
        hit = [j for j, m in enumerate(mus) if abs(m - mu) <= 1e-9 * abs(mu)]
        if len(hit) != 1:
            raise ValueError(f"tracer={mu:g}: the system's tracer mass ratios are {mus}"
                             + (" (more than one matches: pass an index)" if hit else ""))
        return hit[0]

    def select(self, tracer) -> "System":
        """The system with only the tracer species ``tracer`` (index or mass ratio), as a scalar
        tracer."""
        j = self.tracer_index(tracer)
        return dataclasses.replace(self, tracers=(self.tracers[j],), scalar_tracer=True)

    def gas(self) -> "System":
        """The system without its tracers."""
        return dataclasses.replace(self, tracers=(), scalar_tracer=False)

    def differences(self, other: "System") -> list:
        """Names of what differs from ``other`` (empty: the same physics)."""
        out = []
        for k in ("alpha", "z", "model"):
            if getattr(self, k) != getattr(other, k):
                out.append(f"{k} ({_show(getattr(self, k))} vs {_show(getattr(other, k))})")
        if len(self.tracers) != len(other.tracers):
            out.append(f"number of tracer species ({len(self.tracers)} vs {len(other.tracers)})")
        else:
            for j, (a, b) in enumerate(zip(self.tracers, other.tracers)):
                for k in ("mass_ratio", "size_ratio", "alpha12"):
                    if getattr(a, k) != getattr(b, k):
                        out.append(f"tracers[{j}].{k} ({getattr(a, k)!r} vs {getattr(b, k)!r})")
        if self.scalar_tracer != other.scalar_tracer and not out:
            out.append(f"scalar_tracer ({self.scalar_tracer} vs {other.scalar_tracer})")
        return out

    # ------------------------------------------------------------------ theory
    def theory(self, a, *, rule="default", errors="nan"):
        """The theory at shear rate(s) ``a``: :func:`jaxcouette.theory_at` ``(a, system=self)``, a
        ``(gas, impurity)`` pair (:class:`~jaxcouette.theory.SystemTheory`); impurity fields have
        the shape of ``a`` for a scalar tracer, ``a.shape + (n_tracers,)`` otherwise — the shapes of
        a DSMC :class:`~jaxcouette.dsmc.Measurement` of this system."""
        if not _THEORY:  # jaxcouette/__init__ imports jaxcouette.theory, which registers it
            raise RuntimeError("the theory is not loaded: import jaxcouette")
        return _THEORY[0](a, system=self, rule=rule, errors=errors)

    def resolve(self, where, **given) -> dict:
        """The one rule (module docstring) for the keywords ``given`` (name -> value, None: not
        given) beside this system: returns name -> the system's value (``alpha`` or ``z``, the other
        None; ``model``; with tracers ``mass_ratio``, ``size_ratio``, ``alpha12``: a number for a
        scalar tracer, a numpy array (one per species) otherwise; without tracers None, and
        ``size_ratio`` 1.0); ValueError naming both values where a given keyword differs."""
        out = {}
        for name, v in given.items():
            if name not in KEYWORD_DEFAULTS:
                raise ValueError(f"{where}: {name!r} is not a physical keyword of a System")
            mine = self._keyword_value(name)
            if v is not None:
                ref = self.z_value if name == "z" else mine
                if not _same(name, v, ref):
                    whose = (f"the system's {name} = {_show_value(ref)}" if ref is not None else
                             f"the system (which gives {'z = %r' % self.z if name == 'alpha' else 'no tracer species'})")
                    raise ValueError(f"{where}: {name} = {_show_value(v)} contradicts {whose}; give the system alone, "
                                     "or keywords equal to its values")
            out[name] = mine
        return out

    def _keyword_value(self, name):
        if name in ("alpha", "z", "model"):
            return getattr(self, name)
        if not self.tracers:
            return KEYWORD_DEFAULTS[name]
        v = self._per_species(name)
        return v if self.scalar_tracer else np.asarray(v, dtype=float)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        """Lossless JSON-able form (the model by :func:`jaxcouette.models.model_to_dict`)."""
        return {"alpha": self.alpha, "z": self.z, "model": model_to_dict(self.model),
                "tracers": [dataclasses.asdict(t) for t in self.tracers],
                "scalar_tracer": self.scalar_tracer}

    @staticmethod
    def from_dict(d: dict) -> "System":
        return System(alpha=d.get("alpha"), z=d.get("z"), model=model_from_dict(d.get("model", "gk")),
                      tracers=tuple(Tracer(**t) for t in d.get("tracers", ())),
                      scalar_tracer=bool(d.get("scalar_tracer", False)))


#: the package's defaults of the physical keywords (None: none, or "give it")
KEYWORD_DEFAULTS = {"alpha": None, "z": None, "model": "gk", "mass_ratio": None, "size_ratio": 1.0, "alpha12": None}

_THEORY: list = []


def register_theory(fn):
    """Set the function :meth:`System.theory` calls (``jaxcouette.theory`` does, on import: the
    theory sits a layer above the system, which imports no solver)."""
    _THEORY[:] = [fn]
    return fn


def resolve(system, where, *, require=(), **given) -> dict:
    """The physical keywords of an entry point ``where`` (its name, for messages) from ``system``
    and the keywords ``given`` (name -> value; None: not given) by the one rule of the module
    docstring. Without a system: the keywords, None replaced by :data:`KEYWORD_DEFAULTS`. With one:
    :meth:`System.resolve` (its values; a given keyword must equal them). ``require``: names the
    entry point cannot do without (``"alpha"``: the impurity laws; ``"tracers"``: an impurity);
    ValueError when the system lacks them."""
    if system is None:
        return {k: (KEYWORD_DEFAULTS.get(k) if v is None else v) for k, v in given.items()}
    if not isinstance(system, System):
        raise ValueError(f"{where}: system must be a jaxcouette.System, got {type(system).__name__}")
    if "alpha" in require and system.alpha is None:
        raise ValueError(f"{where}: the system gives z = {system.z!r}, not alpha (the impurity laws need the "
                         "restitution alpha)")
    if "tracers" in require and not system.tracers:
        raise ValueError(f"{where}: the system has no tracer species (give it tracers: System.of(..., mass_ratio=...))")
    return system.resolve(where, **given)


def with_species_axis(system, *xs):
    """``xs`` with a trailing axis (for the species) when ``system`` holds several tracers (the shape
    rule of the module docstring: impurity values ``x.shape + (n_tracers,)``); unchanged otherwise
    (no system, no tracers, a scalar tracer). None stays None."""
    if system is None or not system.tracers or system.scalar_tracer:
        return xs if len(xs) != 1 else xs[0]
    from ._config import is_concrete

    def add(x):
        if x is None:
            return None
        if is_concrete(x):
            return np.asarray(x, dtype=float)[..., None]
        import jax.numpy as jnp

        return jnp.asarray(x)[..., None]

    out = tuple(add(x) for x in xs)
    return out if len(out) != 1 else out[0]


def _same(name, given, ref) -> bool:
    """Whether a keyword equals the system's value (models by their canonical physics; numbers
    exactly, a number standing for every species)."""
    if ref is None:
        return False
    if name == "model":
        try:
            return canonical_model(given) == ref
        except ValueError:
            return False
    from ._config import is_concrete

    if not is_concrete(given):
        raise ValueError(f"{name}: a traced value cannot be checked against system= (inside jit/vmap/grad): "
                         "give the system alone, or the keywords alone")
    try:
        g, r = np.asarray(given, dtype=float), np.asarray(ref, dtype=float)
        return bool(np.array_equal(np.broadcast_to(g, np.broadcast_shapes(g.shape, r.shape)),
                                   np.broadcast_to(r, np.broadcast_shapes(g.shape, r.shape))))
    except (TypeError, ValueError):
        return False


def _show_value(v):
    if isinstance(v, (bool, int, float, str, tuple, list)) or v is None:
        return repr(v)
    if hasattr(v, "__array__") and not hasattr(v, "rates"):
        x = np.asarray(v)
        if x.ndim == 0:
            return repr(x.item())
        return repr(x.tolist()) if x.size <= 8 else f"an array of shape {x.shape}"
    return _show(v)


def _show(v):
    return getattr(v, "name", None) and f"{type(v).__name__}({v.name!r})" or repr(v)
