r"""The structure of a DSMC run (docs/theory.md §9): what is simulated, not with which values.

A :class:`Scene` is a frozen, hashable dataclass: it is the static argument of every compiled DSMC
program, so two runs with the same scene share one compilation whatever their physical values
(those live in the :class:`~jaxcouette.dsmc.params.Params` pytree). It declares

* ``boundary``: ``"walls"`` (two diffuse plates at :math:`y=\pm L/2` moving at :math:`\pm U_w/2`,
  planar Couette flow) or ``"lees_edwards"`` (homogeneous periodic shear box, uniform shear flow);
* ``particles`` (gas, species 2) and ``impurities`` (a tuple: particles of each tracer species;
  tracers never act on the gas, so several of them can share one gas, docs/theory.md §9.1);
* ``collisions``: the collision operator (:mod:`jaxcouette.dsmc.collisions`: ``"bgk"``, the
  BGK relaxation + drag of the kinetic model, or ``"hard_spheres"``, inelastic hard spheres),
  ``model`` (collision-frequency preset: for ``"bgk"`` it fixes z(α) and the impurity laws β(χ),
  z1(χ); for ``"hard_spheres"`` only the reduction of the results, ν2 = that preset's law), and
  ``drag`` (whether the inelastic drag terms are compiled in at all: an elastic scene has none);
* the numerics that fix array shapes or program structure: ``cells``, ``sample`` (moment columns
  accumulated), ``sample_every``, and ``precision`` (``"float64"``, or ``"float32"`` particle arrays
  with float64 cell sums and accumulators; per run, JAX's global configuration is never touched).

Simulation units (docs/theory.md §9.1): :math:`m_2 = 1`, mean gas density 1, :math:`k_B = 1`,
:math:`\nu_2 = c\, n_2 T_2^{1/2}` with :math:`c = 1`; the mean free path of the gas at density 1 is
:math:`\lambda = (2T/m_2)^{1/2}/\nu = \sqrt 2` at every temperature (:data:`MEAN_FREE_PATH`).
"""
from __future__ import annotations

import dataclasses
from typing import Optional, Tuple, Union

import jax.numpy as jnp

from .._validate import choice, scalar
from ..models import CollisionModel, CustomModel, canonical_model, get_model, model_from_dict, model_to_dict

__all__ = ["MEAN_FREE_PATH", "SAMPLE_CHOICES", "BOUNDARIES", "PRECISIONS", "Scene"]

#: Mean free path (2T/m)^{1/2}/nu of the gas at unit density in simulation units (any T).
MEAN_FREE_PATH = 2.0 ** 0.5

SAMPLE_CHOICES = ("density", "velocity", "temperature", "pressure", "heat_flux")
BOUNDARIES = ("walls", "lees_edwards")
PRECISIONS = ("float64", "float32")


@dataclasses.dataclass(frozen=True)
class Scene:
    """Everything static about a DSMC run (see the module docstring).

    Args:
        particles: number of simulated gas particles.
        impurities: particles of each impurity (tracer) species; ``()`` for none. An int means
            one species.
        boundary: ``"walls"`` or ``"lees_edwards"``.
        cells: cells across the channel (walls). Lees–Edwards moments are box-global (one cell).
        collisions: collision operator name (:data:`jaxcouette.dsmc.collisions.OPERATORS`):
            ``"bgk"`` (the kinetic model) or ``"hard_spheres"`` (inelastic hard spheres, Bird's NTC;
            needs >= 10 particles per cell of every species; ``drag`` is then ignored and stored as
            True; Lees–Edwards boxes pair particles within ``cells`` slabs in y).
        model: collision-frequency preset ``"gk"``/``"viscosity"`` or a model object; stored
            canonical (:func:`jaxcouette.models.canonical_model`: ``jc.GK`` and ``"gk"`` give the
            same scene, one compilation, and accept each other's checkpoints).
        drag: compile the drag terms (gas: ζ2 = z ν2; impurity: ζ12 = z1 ν2). ``False`` only for
            elastic runs (α = 1, and α12 = 1 with the "gk" laws); checked against the parameters.
        sample: moments to accumulate, a subset of :data:`SAMPLE_CHOICES`.
        sample_every: sample every this many steps.
        precision: ``"float64"`` or ``"float32"`` particle state (cell sums and accumulators are
            float64 either way).
        scalar_tracer: one tracer species declared as a number (``mass_ratio=2.0``): the impurity
            fields of a measurement are then scalars (numpy rule; ``None``: True when
            ``impurities`` is given as an int). It shapes results only, not the program: it takes no
            part in scene equality or hashing.
        velocity_histograms: sample histograms of the reduced peculiar velocity (opt-in, see
            :mod:`jaxcouette.dsmc.histograms`): ``None``/``False`` (default: the program is the one
            without histograms), ``True`` (60 bins on [-6, 6], 2-D 40² on [-4, 4]², central 20 %
            of the cells) or a dict of :class:`~jaxcouette.dsmc.histograms.HistogramSettings`
            fields. Stored as ``HistogramSettings`` or None.
        hcs: the homogeneous cooling state in its scaled form (:mod:`jaxcouette.dsmc.hcs`; a
            Lees–Edwards box run with shear rate 0): after every step all velocities are
            rescaled about the gas mean velocity to the gas energy before the step, and the
            sampling steps accumulate the HCS observables (ζ*, ⟨c²⟩, ⟨c⁴⟩, T_j/T_2). Default
            False (the program is the one without it).
    """

    particles: int
    impurities: Tuple[int, ...] = ()
    boundary: str = "walls"
    cells: int = 100
    collisions: str = "bgk"
    model: Union[str, CollisionModel, CustomModel] = "gk"
    drag: bool = True
    sample: Tuple[str, ...] = SAMPLE_CHOICES
    sample_every: int = 5
    precision: str = "float64"
    scalar_tracer: Optional[bool] = dataclasses.field(default=None, compare=False)
    velocity_histograms: Optional[tuple] = None
    hcs: bool = False

    def __post_init__(self):
        from .collisions import OPERATORS

        scalar("particles", self.particles, 2, integer=True)
        as_int = isinstance(self.impurities, int)
        imp = (self.impurities,) if as_int else tuple(self.impurities)
        st = as_int if self.scalar_tracer is None else self.scalar_tracer
        if not isinstance(st, bool) or (st and len(imp) != 1):
            raise ValueError(f"scalar_tracer must be True (with exactly one impurity species) or False, "
                             f"got {self.scalar_tracer!r} with {len(imp)} species")
        object.__setattr__(self, "scalar_tracer", st)
        for n in imp:
            scalar("impurity particles", n, 2, integer=True)
        object.__setattr__(self, "impurities", tuple(int(n) for n in imp))
        choice("boundary", self.boundary, BOUNDARIES)
        scalar("cells", self.cells, 1, integer=True)
        choice("collisions", self.collisions, tuple(OPERATORS))
        object.__setattr__(self, "model", canonical_model(self.model))
        if not isinstance(self.drag, bool):
            raise ValueError(f"drag must be True or False, got {self.drag!r}")
        scalar("sample_every", self.sample_every, 1, integer=True)
        sample = (self.sample,) if isinstance(self.sample, str) else tuple(self.sample)
        for s in sample:
            choice("sample entries", s, SAMPLE_CHOICES)
        # canonical order, no duplicates: keeps the scene hash stable
        object.__setattr__(self, "sample", tuple(s for s in SAMPLE_CHOICES if s in sample))
        choice("precision", self.precision, PRECISIONS)
        from .histograms import histogram_settings

        object.__setattr__(self, "velocity_histograms", histogram_settings(self.velocity_histograms))
        if not isinstance(self.hcs, bool):
            raise ValueError(f"hcs must be True or False, got {self.hcs!r}")
        if self.hcs and self.boundary != "lees_edwards":
            raise ValueError(f"hcs: the homogeneous cooling state is a periodic box, boundary='lees_edwards' "
                             f"(with shear_rate 0), got boundary={self.boundary!r}")
        if self.collisions == "hard_spheres":
            self._check_hard_spheres()

    def _check_hard_spheres(self):
        from .collisions import HS_MIN_PARTICLES_PER_CELL as k

        m = get_model(self.model)
        if not hasattr(m, "K"):
            raise ValueError(f"model: hard spheres are reduced with a preset's collision frequency "
                             f"('gk', 'viscosity' or a CollisionModel), got {m.name!r}")
        for name, n in (("particles", self.particles),) + tuple(
                (f"impurities[{j}]", n) for j, n in enumerate(self.impurities)):
            if n < k * self.cells:
                raise ValueError(
                    f"{name}: collisions='hard_spheres' needs at least {k} particles per collision "
                    f"cell (cells={self.cells}), i.e. {name} >= {k * self.cells}; got {n}")
        # the inelasticity is in the collision rule: no drag terms, whatever was asked
        object.__setattr__(self, "drag", True)

    # ---- derived static properties (what the compiled step contains) ----
    @property
    def lees_edwards(self) -> bool:
        return self.boundary == "lees_edwards"

    @property
    def ncells(self) -> int:
        """Cells of the collision and sampling grid (1 for the homogeneous Lees–Edwards box)."""
        return 1 if self.lees_edwards else self.cells

    @property
    def n_impurities(self) -> int:
        return len(self.impurities)

    @property
    def species(self) -> Tuple[str, ...]:
        """Species names: ``"gas"``, then ``"impurity0"``, ``"impurity1"``, ..."""
        return ("gas",) + tuple(f"impurity{i}" for i in range(self.n_impurities))

    @property
    def species_particles(self) -> Tuple[int, ...]:
        return (self.particles,) + self.impurities

    @property
    def total_particles(self) -> int:
        return sum(self.species_particles)

    @property
    def dtype(self):
        """dtype of the particle arrays."""
        return jnp.float32 if self.precision == "float32" else jnp.float64

    @property
    def collision_model(self):
        return get_model(self.model)

    @property
    def operator(self):
        """The collision operator object (:mod:`jaxcouette.dsmc.collisions`)."""
        from .collisions import OPERATORS

        return OPERATORS[self.collisions]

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

    def species_index(self, species) -> int:
        """Index of a species given by name (``"gas"``, ``"impurity0"``, ...) or index."""
        if isinstance(species, str):
            if species == "impurity" and self.n_impurities == 1:
                return 1
            if species not in self.species:
                raise ValueError(f"species must be one of {self.species}, got {species!r}")
            return self.species.index(species)
        return scalar("species", species, 0, len(self.species) - 1, integer=True)

    def to_dict(self, *, strict: bool = True) -> dict:
        """JSON-able and lossless: :meth:`from_dict` gives an equal scene (the model by
        :func:`jaxcouette.models.model_to_dict`, a CustomModel by reference to its importable
        functions). ``strict=False`` (metadata only) describes a model whose functions cannot be
        imported by its name instead of raising."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        try:
            d["model"] = model_to_dict(self.model)
        except ValueError:
            if strict:
                raise
            d["model"] = {"kind": "CustomModel", "name": self.model.name, "importable": False}
        d["impurities"] = list(self.impurities)
        d["sample"] = list(self.sample)
        if self.velocity_histograms is None:  # off: the dict of a scene without histograms
            del d["velocity_histograms"]
        else:
            d["velocity_histograms"] = dict(self.velocity_histograms._asdict())
        if not self.hcs:  # off: the dict of a scene of the revisions before the option
            del d["hcs"]
        return d

    @staticmethod
    def from_dict(d: dict) -> "Scene":
        d = dict(d)
        d["impurities"] = tuple(d.get("impurities", ()))
        d["sample"] = tuple(d["sample"])
        d["model"] = model_from_dict(d.get("model", "gk"))
        d.setdefault("scalar_tracer", False)
        return Scene(**d)
