r"""Scene description for the DSMC of the kinetic model (THEORY.md §9).

A :class:`Scene` is a frozen (hashable, static) dataclass that declares *which physics* a run
contains; :func:`jaxcouette.dsmc.simulate` compiles a step that contains exactly those effects:

* boundary: :class:`Walls` (two diffuse plates at :math:`y=\pm L/2` moving at :math:`\pm U_w/2`,
  temperature :math:`T_w`) or :class:`LeesEdwards` (homogeneous periodic shear box, uniform shear
  flow);
* gas: BGK relaxation (always) and the inelastic drag (only when :math:`z = \zeta_2/\nu_2 \ne 0`,
  i.e. :math:`\alpha < 1`);
* impurity: the tracer population (only when ``impurity`` is given), with its own relaxation
  towards :math:`f_{12}` and drag (the drag only when :math:`z_1 \not\equiv 0`);
* sampled moments: any subset of ``("density", "velocity", "temperature", "pressure",
  "heat_flux")``; only the columns needed are accumulated.

Simulation units (THEORY.md §9.1): :math:`m_2 = 1`, mean gas density 1, :math:`k_B = 1`,
:math:`\nu_2 = c\, n_2 T_2^{1/2}` with :math:`c = 1`. The wall temperature ``T_w`` is free (the
reduced results depend only on :math:`U_w/T_w^{1/2}` and :math:`L`); the mean free path of the gas
at density 1 is :math:`\lambda = (2T/m_2)^{1/2}/\nu = \sqrt 2` for *every* temperature, so lengths
in mean free paths are converted by :data:`MEAN_FREE_PATH` (= √2).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional, Tuple, Union

from .._validate import scalar
from ..models import CollisionModel, CustomModel, get_model

__all__ = [
    "MEAN_FREE_PATH",
    "SAMPLE_CHOICES",
    "Walls",
    "LeesEdwards",
    "Gas",
    "Impurity",
    "Scene",
    "couette_scene",
    "usf_scene",
]

#: Mean free path (2T/m)^{1/2}/nu of the gas at unit density in simulation units (any T).
MEAN_FREE_PATH = math.sqrt(2.0)

SAMPLE_CHOICES = ("density", "velocity", "temperature", "pressure", "heat_flux")


@dataclasses.dataclass(frozen=True)
class Walls:
    """Two diffuse walls at ``y = ±length/2`` moving along x at ``±wall_speed/2``.

    Args:
        length: plate separation L in simulation units (L = length_in_mfp · √2).
        wall_speed: relative speed U_w of the two walls (top wall at +U_w/2).
        wall_temperature: T_w of both walls (k_B = 1).
    """

    length: float
    wall_speed: float
    wall_temperature: float = 1.0

    def __post_init__(self):
        scalar("length", self.length, 0.0, lo_open=True)
        scalar("wall_speed", self.wall_speed)
        scalar("wall_temperature", self.wall_temperature, 0.0, lo_open=True)


@dataclasses.dataclass(frozen=True)
class LeesEdwards:
    """Homogeneous periodic box of height ``length`` with Lees–Edwards shear boundaries.

    The imposed flow is ``u_x = shear_rate · y``; the gas relaxes and is dragged relative to it,
    with box-global moments (and box-global exact conservation, harmless for the whole box,
    THEORY.md §9.6). The temperature evolves until the reduced shear rate
    ``a = shear_rate/nu(T)`` is steady (uniform shear flow, ``a -> a_th``).

    Args:
        length: box height (only sets the Lees–Edwards image velocity shear_rate·length).
        shear_rate: du_x/dy in simulation units.
        initial_temperature: temperature of the initial Maxwellian.
    """

    length: float
    shear_rate: float
    initial_temperature: float = 1.0

    def __post_init__(self):
        scalar("length", self.length, 0.0, lo_open=True)
        scalar("shear_rate", self.shear_rate)
        scalar("initial_temperature", self.initial_temperature, 0.0, lo_open=True)


@dataclasses.dataclass(frozen=True)
class Gas:
    """The granular gas (species 2, mass 1).

    Args:
        particles: number of simulated gas particles.
        alpha: restitution coefficient in (0, 1]; alpha = 1 removes the drag step.
        model: collision-frequency preset ``"gk"`` or ``"viscosity"`` (or a model object), fixing
            z = zeta_2/nu_2 (THEORY.md §2).
    """

    particles: int
    alpha: float
    model: Union[str, CollisionModel, CustomModel] = "gk"

    def __post_init__(self):
        scalar("particles", self.particles, 2, integer=True)
        scalar("alpha", self.alpha, 0.0, 1.0, lo_open=True)
        get_model(self.model)

    @property
    def z(self) -> float:
        """z = zeta_2/nu_2 of the preset (0 for alpha = 1)."""
        return float(get_model(self.model).z(float(self.alpha)))


@dataclasses.dataclass(frozen=True)
class Impurity:
    """Tracer impurity population (species 1); never acts on the gas.

    Args:
        particles: number of simulated impurity particles (the tracer limit x1 -> 0 is exact:
            they do not feed back, so as many as the gas ones may be used).
        mass_ratio: mu = m1/m2 > 0.
        size_ratio: omega = d1/d2 > 0.
        alpha12: impurity–gas restitution in (0, 1]; None means alpha12 = alpha.
    """

    particles: int
    mass_ratio: float
    size_ratio: float = 1.0
    alpha12: Optional[float] = None

    def __post_init__(self):
        scalar("impurity particles", self.particles, 2, integer=True)
        scalar("mass_ratio", self.mass_ratio, 0.0, lo_open=True)
        scalar("size_ratio", self.size_ratio, 0.0, lo_open=True)
        if self.alpha12 is not None:
            scalar("alpha12", self.alpha12, 0.0, 1.0, lo_open=True)


@dataclasses.dataclass(frozen=True)
class Scene:
    """Everything static about a DSMC run.

    Args:
        boundary: :class:`Walls` or :class:`LeesEdwards`.
        gas: :class:`Gas`.
        impurity: :class:`Impurity` or None (no tracer population, nothing paid for it).
        cells: number of cells across the channel (Walls; Lees–Edwards uses box-global moments
            and ignores it apart from profile sampling, which is global there).
        dt: time step in simulation units (recommended nu_max·dt ≈ 0.01–0.03).
        sample: moments to accumulate, a subset of :data:`SAMPLE_CHOICES`.
        sample_every: sample every this many steps.
    """

    boundary: Union[Walls, LeesEdwards]
    gas: Gas
    impurity: Optional[Impurity] = None
    cells: int = 100
    dt: float = 0.01
    sample: Tuple[str, ...] = SAMPLE_CHOICES
    sample_every: int = 5

    def __post_init__(self):
        if not isinstance(self.boundary, (Walls, LeesEdwards)):
            raise ValueError(f"boundary must be Walls or LeesEdwards, got {type(self.boundary).__name__}")
        if not isinstance(self.gas, Gas):
            raise ValueError(f"gas must be a Gas, got {type(self.gas).__name__}")
        if self.impurity is not None and not isinstance(self.impurity, Impurity):
            raise ValueError(f"impurity must be an Impurity or None, got {type(self.impurity).__name__}")
        scalar("cells", self.cells, 1, integer=True)
        scalar("dt", self.dt, 0.0, lo_open=True)
        scalar("sample_every", self.sample_every, 1, integer=True)
        sample = tuple(self.sample)
        for s in sample:
            if s not in SAMPLE_CHOICES:
                raise ValueError(f"sample entries must be among {SAMPLE_CHOICES}, got {s!r}")
        # canonical order, no duplicates: keeps the scene hash stable
        object.__setattr__(self, "sample", tuple(s for s in SAMPLE_CHOICES if s in sample))

    # ---- derived static properties (what the compiled step contains) ----
    @property
    def lees_edwards(self) -> bool:
        return isinstance(self.boundary, LeesEdwards)

    @property
    def z(self) -> float:
        return self.gas.z

    @property
    def has_gas_drag(self) -> bool:
        """The drag step exists only for z != 0 (alpha < 1)."""
        return self.z != 0.0

    @property
    def alpha12(self) -> float:
        if self.impurity is None:
            raise ValueError("scene has no impurity")
        return self.gas.alpha if self.impurity.alpha12 is None else self.impurity.alpha12

    @property
    def has_impurity_drag(self) -> bool:
        """Impurity drag is absent when alpha12 = 1 in the "gk" family member rho = 1."""
        if self.impurity is None:
            return False
        m = get_model(self.gas.model)
        if isinstance(m, CollisionModel):
            return not (self.alpha12 == 1.0 and m.rho == 1.0)
        return True

    @property
    def sample_columns(self) -> Tuple[str, ...]:
        """Raw per-cell moment sums accumulated (names of the columns)."""
        s = set(self.sample)
        cols = ["1"]
        if s & {"velocity", "temperature", "pressure", "heat_flux"}:
            cols += ["x", "y", "z"]
        if s & {"pressure", "heat_flux"}:
            cols += ["xx", "yy", "zz", "xy", "xz", "yz"]
        elif "temperature" in s:
            cols += ["xx", "yy", "zz"]
        if "heat_flux" in s:
            cols += ["v2x", "v2y", "v2z"]
        return tuple(cols)

    @property
    def species(self) -> Tuple[str, ...]:
        return ("gas",) if self.impurity is None else ("gas", "impurity")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["boundary_kind"] = type(self.boundary).__name__
        m = self.gas.model
        d["gas"]["model"] = m if isinstance(m, str) else getattr(m, "name", repr(m))
        return d

    @staticmethod
    def from_dict(d: dict) -> "Scene":
        d = dict(d)
        kind = d.pop("boundary_kind")
        b = (Walls if kind == "Walls" else LeesEdwards)(**d.pop("boundary"))
        g = Gas(**d.pop("gas"))
        imp = d.pop("impurity")
        imp = None if imp is None else Impurity(**imp)
        d["sample"] = tuple(d["sample"])
        return Scene(boundary=b, gas=g, impurity=imp, **d)


def couette_scene(
    *,
    alpha,
    wall_speed,
    length,
    particles,
    wall_temperature=1.0,
    mass_ratio=None,
    size_ratio=1.0,
    alpha12=None,
    impurity_particles=None,
    model="gk",
    cells=100,
    dt=0.01,
    sample=SAMPLE_CHOICES,
    sample_every=5,
) -> Scene:
    """Couette scene in simulation units (length L and dt as in THEORY.md §9.1, not in mfp)."""
    imp = None
    if mass_ratio is not None:
        imp = Impurity(
            particles=particles if impurity_particles is None else impurity_particles,
            mass_ratio=mass_ratio,
            size_ratio=size_ratio,
            alpha12=alpha12,
        )
    return Scene(
        boundary=Walls(length=length, wall_speed=wall_speed, wall_temperature=wall_temperature),
        gas=Gas(particles=particles, alpha=alpha, model=model),
        impurity=imp,
        cells=cells,
        dt=dt,
        sample=tuple(sample),
        sample_every=sample_every,
    )


def usf_scene(*, alpha, shear_rate, particles, length=1.0, initial_temperature=1.0, model="gk",
              dt=0.01, sample_every=5, mass_ratio=None, size_ratio=1.0, alpha12=None) -> Scene:
    """Homogeneous Lees–Edwards uniform-shear-flow scene (THEORY.md §9.6)."""
    imp = None
    if mass_ratio is not None:
        imp = Impurity(particles=particles, mass_ratio=mass_ratio, size_ratio=size_ratio, alpha12=alpha12)
    return Scene(
        boundary=LeesEdwards(length=length, shear_rate=shear_rate, initial_temperature=initial_temperature),
        gas=Gas(particles=particles, alpha=alpha, model=model),
        impurity=imp,
        cells=1,
        dt=dt,
        sample=("density", "velocity", "temperature", "pressure", "heat_flux"),
        sample_every=sample_every,
    )
