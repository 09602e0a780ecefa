r"""Collision-frequency conventions ("presets") of the kinetic model.

The seed paper only states that the effective collision frequency is
:math:`\nu_2 \propto n_2 T_2^{1/2}`; the normalisation :math:`\nu = (1+\alpha) K n d^2 (T/m)^{1/2}`
is a modelling choice. Every preset belongs to the one-parameter family labelled by
:math:`\rho = (8\sqrt\pi/3)/K`:

.. math::

    z \equiv \zeta_2/\nu_2 = \rho (1-\alpha)/2, \qquad
    \beta(\chi) = \frac{1+\alpha_{12}}{1+\alpha}\Big(\frac{1+\omega}{2}\Big)^2
                  \Big(\frac{1+\chi/\mu}{2}\Big)^{1/2},

    z_1(\chi) = \rho\, z_1^{gk}(\chi) + (\rho-1)\,\beta(\chi)\,\frac{2\mu(1-1/\chi)}{(1+\mu)^2},
    \qquad
    z_1^{gk}(\chi) = \frac{1-\alpha_{12}^2}{1+\alpha}\Big(\frac{1+\omega}{2}\Big)^2
                  \Big(\frac{1+\chi/\mu}{2}\Big)^{1/2} \frac{1+\mu/\chi}{(1+\mu)^2},

    \tau(\chi) = T_{12}/T_2 = \frac{(1+\mu^2)\chi + 2\mu}{(1+\mu)^2}.

* ``"gk"`` (default, :math:`\rho = 1`, :math:`K = 8\sqrt\pi/3`): the relaxation term reproduces the
  elastic-hard-sphere momentum/energy transfer between Maxwellians; :math:`\nu = (5/6)(1+\alpha)p/\eta_0`.
* ``"viscosity"`` (:math:`\rho = 5/3`, :math:`K = 8\sqrt\pi/5`): :math:`\nu_{22}` fitted to the
  elastic Navier--Stokes shear viscosity, :math:`\nu = ((1+\alpha)/2) p/\eta_0`; :math:`\zeta_{12}` is
  re-fixed so that the total energy transfer stays the inelastic-hard-sphere value.

All quantities are dimensionless ratios to the gas collision frequency :math:`\nu_2`.
A user can supply other laws with :class:`CustomModel`.

:math:`z = \rho(1-\alpha)/2` and its inverse :math:`\alpha = 1 - 2z/\rho` are written once, in
:class:`Laws` (:data:`FAMILY`); :class:`CollisionModel` uses them. The checked public evaluations
(:func:`~jaxcouette.zeta_over_nu`, :func:`~jaxcouette.impurity_rates`) are in :mod:`jaxcouette.rates`.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable, NamedTuple

import jax.numpy as jnp
import numpy as np

from ._validate import check_real

__all__ = [
    "CollisionModel",
    "CustomModel",
    "ImpurityRates",
    "GK",
    "VISCOSITY",
    "PRESETS",
    "get_model",
    "resolve_z",
    "canonical_model",
    "model_to_dict",
    "model_from_dict",
    "Laws",
    "FAMILY",
    "model_laws",
]


class ImpurityRates(NamedTuple):
    """The impurity laws at a temperature ratio χ (all dimensionless: rates over ν₂, τ = T₁₂/T₂)."""

    beta: object
    z1: object
    tau: object


@dataclasses.dataclass(frozen=True)
class CollisionModel:
    """A member of the preset family, labelled by ``rho = (8 sqrt(pi)/3)/K``.

    Attributes:
        name: label used in outputs.
        rho: ratio of the transfer-matching constant ``8 sqrt(pi)/3`` to the model's ``K``.
    """

    name: str
    rho: float

    @property
    def K(self) -> float:
        """Collision-frequency constant ``K`` in ``nu = (1 + alpha) K n d^2 (T/m)^{1/2}``."""
        return (8.0 * math.sqrt(math.pi) / 3.0) / self.rho

    def z(self, alpha):
        """Gas ratio ``z = zeta_2/nu_2 = rho (1 - alpha)/2`` (:meth:`Laws.z` of :data:`FAMILY`)."""
        return FAMILY.z(alpha, self.rho)

    def alpha(self, z):
        """The inverse of :meth:`z`: ``alpha = 1 - 2 z / rho`` (:meth:`Laws.alpha` of :data:`FAMILY`)."""
        return FAMILY.alpha(z, self.rho)

    def rates(self, chi, *, alpha, alpha12, mass_ratio, size_ratio):
        """Impurity laws :class:`ImpurityRates` ``(beta, z1, tau)`` at temperature ratio ``chi``."""
        beta, z1_gk, tau = _gk_rates(chi, alpha, alpha12, mass_ratio, size_ratio)
        if self.rho == 1.0:
            return ImpurityRates(beta, z1_gk, tau)
        mu = mass_ratio
        one_minus_tau_over_chi = 2.0 * mu * (1.0 - 1.0 / chi) / (1.0 + mu) ** 2
        z1 = self.rho * z1_gk + (self.rho - 1.0) * beta * one_minus_tau_over_chi
        return ImpurityRates(beta, z1, tau)


@dataclasses.dataclass(frozen=True)
class CustomModel:
    """User-supplied collision laws, for research on other kinetic models.

    Args:
        name: label.
        z_of_alpha: ``alpha -> z`` (gas cooling rate / collision frequency).
        rates_fn: ``rates_fn(chi, *, alpha, alpha12, mass_ratio, size_ratio) -> (beta, z1, tau)``,
            JAX-traceable and smooth in every argument (it is differentiated by the
            implicit-function rule); called with keyword arguments.
    """

    name: str
    z_of_alpha: Callable
    rates_fn: Callable | None = None

    def z(self, alpha):
        return self.z_of_alpha(alpha)

    def rates(self, chi, *, alpha, alpha12, mass_ratio, size_ratio):
        if self.rates_fn is None:
            raise ValueError(f"model {self.name!r} has no impurity laws (rates_fn)")
        return ImpurityRates(*self.rates_fn(chi, alpha=alpha, alpha12=alpha12, mass_ratio=mass_ratio,
                                            size_ratio=size_ratio))


def _gk_rates(chi, alpha, alpha12, mu, omega):
    size = ((1.0 + omega) / 2.0) ** 2
    speed = jnp.sqrt((1.0 + chi / mu) / 2.0)
    beta = (1.0 + alpha12) / (1.0 + alpha) * size * speed
    z1 = (1.0 - alpha12**2) / (1.0 + alpha) * size * speed * (1.0 + mu / chi) / (1.0 + mu) ** 2
    tau = ((1.0 + mu**2) * chi + 2.0 * mu) / (1.0 + mu) ** 2
    return beta, z1, tau


class Laws:
    """The collision laws as a solver program sees them: a static object plus one number ``rho``
    passed as *data*. ``z(alpha, rho)`` and ``rates(chi, rho, *, alpha, alpha12, mass_ratio,
    size_ratio)``, and the inverse of z, ``alpha(z, rho)``. For the preset family (:data:`FAMILY`) rho is the family label, so every
    :class:`CollisionModel` — ``"gk"``, ``"viscosity"`` or any other rho — runs in the same
    compiled program (a preset is a number, not a program); a :class:`CustomModel` is its own
    static laws (one program per model) and ignores rho. Obtain them with :func:`model_laws`."""

    def z(self, alpha, rho):
        raise NotImplementedError

    def alpha(self, z, rho):
        raise NotImplementedError

    def rates(self, chi, rho, *, alpha, alpha12, mass_ratio, size_ratio):
        raise NotImplementedError


@dataclasses.dataclass(frozen=True)
class _FamilyLaws(Laws):
    """Laws of the preset family (module docstring) with rho traced: the formulas of
    :class:`CollisionModel`, term for term (at rho = 1 the extra term is exactly 0)."""

    def z(self, alpha, rho):
        """z = rho (1 - alpha)/2: the one place this law is written."""
        return rho * (1.0 - alpha) / 2.0

    def alpha(self, z, rho):
        """alpha = 1 - 2 z / rho (the inverse of :meth:`z`): the one place it is written."""
        return 1.0 - 2.0 * z / rho

    def rates(self, chi, rho, *, alpha, alpha12, mass_ratio, size_ratio):
        beta, z1_gk, tau = _gk_rates(chi, alpha, alpha12, mass_ratio, size_ratio)
        mu = mass_ratio
        one_minus_tau_over_chi = 2.0 * mu * (1.0 - 1.0 / chi) / (1.0 + mu) ** 2
        return ImpurityRates(beta, rho * z1_gk + (rho - 1.0) * beta * one_minus_tau_over_chi, tau)


@dataclasses.dataclass(frozen=True)
class _CustomLaws(Laws):
    """A :class:`CustomModel`'s own laws (rho unused)."""

    model: "CustomModel"

    def z(self, alpha, rho):
        return self.model.z(alpha)

    def alpha(self, z, rho):
        raise ValueError(f"model {self.model.name!r}: a CustomModel's z(alpha) has no inverse here (give alpha, "
                         "not z, where its laws need alpha)")

    def rates(self, chi, rho, *, alpha, alpha12, mass_ratio, size_ratio):
        return self.model.rates(chi, alpha=alpha, alpha12=alpha12, mass_ratio=mass_ratio, size_ratio=size_ratio)


#: The laws of every :class:`CollisionModel` (rho as data).
FAMILY = _FamilyLaws()


def model_laws(model):
    """``(laws, rho)`` of a model for the solver programs: :data:`FAMILY` and the model's rho for a
    preset or any :class:`CollisionModel`; the model's own static laws and 1.0 for a
    :class:`CustomModel` (see :class:`Laws`)."""
    m = get_model(model)
    if isinstance(m, CollisionModel):
        return FAMILY, float(m.rho)
    return _CustomLaws(m), 1.0


GK = CollisionModel("gk", 1.0)
VISCOSITY = CollisionModel("viscosity", 5.0 / 3.0)
PRESETS = {"gk": GK, "viscosity": VISCOSITY}


def get_model(model) -> CollisionModel | CustomModel:
    """Return the model object for a preset name or pass a model object through."""
    if isinstance(model, (CollisionModel, CustomModel)):
        return model
    if isinstance(model, str) and model in PRESETS:
        return PRESETS[model]
    raise ValueError(
        f"model must be one of {sorted(PRESETS)} or a CollisionModel/CustomModel, got {model!r}"
    )


def canonical_model(model):
    """The one representation of a model's physics: a preset's name (``"gk"``, ``"viscosity"``) for
    the presets and for any :class:`CollisionModel` with a preset's ``rho`` (the physics of the
    family is ``rho`` alone; its ``name`` is a label), else the model object itself
    (a :class:`CollisionModel` with a float ``rho``, or a :class:`CustomModel`). Equal physics
    compares and hashes equal: ``canonical_model(GK) == canonical_model("gk") == "gk"``."""
    m = get_model(model)
    if isinstance(m, CollisionModel):
        for name, p in PRESETS.items():
            if float(m.rho) == p.rho:
                return name
        return CollisionModel(str(m.name), float(m.rho))
    return m


def _function_ref(f, what):
    mod, qual = getattr(f, "__module__", None), getattr(f, "__qualname__", None)
    if not mod or not qual or "<" in qual:
        raise ValueError(f"model: a CustomModel is saved by reference to its functions; {what} "
                         f"({f!r}) is not importable (a lambda or a local function): define it at "
                         "module level to save, load or resume a run with this model")
    return f"{mod}:{qual}"


def _import_ref(ref):
    import importlib

    mod, qual = ref.split(":")
    obj = importlib.import_module(mod)
    for part in qual.split("."):
        obj = getattr(obj, part)
    return obj


def model_to_dict(model):
    """JSON-able lossless form of a model: the preset name, ``{"kind": "CollisionModel", "name",
    "rho"}``, or ``{"kind": "CustomModel", "name", "z_of_alpha", "rates_fn"}`` with the functions
    as importable ``"module:qualname"`` references (ValueError for a lambda or local function)."""
    m = canonical_model(model)
    if isinstance(m, str):
        return m
    if isinstance(m, CollisionModel):
        return {"kind": "CollisionModel", "name": m.name, "rho": m.rho}
    return {"kind": "CustomModel", "name": m.name, "z_of_alpha": _function_ref(m.z_of_alpha, "z_of_alpha"),
            "rates_fn": None if m.rates_fn is None else _function_ref(m.rates_fn, "rates_fn")}


def model_from_dict(d):
    """Inverse of :func:`model_to_dict` (returns the canonical model)."""
    if isinstance(d, str):
        return canonical_model(d)
    if not isinstance(d, dict) or d.get("kind") not in ("CollisionModel", "CustomModel"):
        raise ValueError(f"model: not a saved model description: {d!r}")
    if d["kind"] == "CollisionModel":
        return canonical_model(CollisionModel(d["name"], float(d["rho"])))
    try:
        z = _import_ref(d["z_of_alpha"])
        r = None if d.get("rates_fn") is None else _import_ref(d["rates_fn"])
    except (ImportError, AttributeError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"model: the functions of the saved CustomModel {d.get('name')!r} cannot be "
                         f"imported ({type(e).__name__}: {e})") from None
    return CustomModel(d["name"], z, r)


def resolve_z(alpha, z, model, *, check=True):
    """z from either ``alpha`` (through the preset ``model``) or directly (exactly one of them).

    With ``check`` (a concrete call that raises on bad input) invalid values raise ``ValueError``;
    otherwise they become NaN (the documented NaN policy). Returns a float array.
    """
    if (alpha is None) == (z is None):
        raise ValueError("give exactly one of alpha (restitution, in (0, 1]) or z (= zeta/nu >= 0)")
    from ._config import is_concrete

    xp = np if is_concrete(alpha, z) else jnp  # concrete: numpy on the host, no device program
    if z is None:
        m = get_model(model)
        check_real("alpha", alpha, 0.0, 1.0, lo_open=True, values=check)
        alpha = xp.asarray(alpha, dtype=float)
        ok = (alpha > 0) & (alpha <= 1)
        return xp.where(ok, xp.asarray(m.z(xp.where(ok, alpha, 0.5))), np.nan)
    check_real("z", z, 0.0, None, values=check)
    z = xp.asarray(z, dtype=float)
    return xp.where(z >= 0, z, np.nan)
