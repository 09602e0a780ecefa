r"""Discretisation settings of the kinetic solver and the per-wall keywords (docs/kinetic.md §2).

:class:`Discretisation` is a frozen (hashable) value: it is static data of the compiled programs.
The walls follow the package's per-wall API (the DSMC takes the same keywords):
``wall_speed`` (lower wall at −U/2, upper at +U/2), ``wall_temperature`` (both walls), and the
optional overrides ``wall_temperature_lower``, ``wall_temperature_upper``, ``wall_velocity_lower``,
``wall_velocity_upper``; each may be a number or a 1-d sequence (ensemble members).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .._validate import scalar, show

__all__ = ["Discretisation", "walls_from_keywords", "FAST", "DEFAULT", "FINE"]


@dataclasses.dataclass(frozen=True)
class Discretisation:
    """How the kinetic equation is discretised and iterated.

    Attributes:
        cells: finite-volume cells across the channel (uniform, width L/cells).
        vx: v_x nodes (uniform, on the flow-velocity range ± ``cutoff`` hottest thermal speeds).
        vy: v_y nodes (even; vy/2 per half-range, none at v_y = 0), clustered near v_y = 0 by the
            sinh map of :func:`~jaxcouette.kinetic.grid.velocity_grid`.
        cutoff: velocity range in thermal speeds (T_hi/m)^{1/2} of the hottest cell.
        cluster: ratio of the v_y spacing at the edge of the grid to that at v_y = 0.
        vx_band: None (uniform v_x nodes) or (k, r) (default (4, 2.5)): v_x nodes dense in the band of
            flow velocities widened by k thermal speeds of the coldest temperature (walls included) —
            where the cold distributions, the walls' emission among them, sit — and up to r times
            sparser in the hot tails outside it (:func:`~jaxcouette.kinetic.grid.band_grid`). With
            uniform nodes a fast channel's heavy tracer is not resolved (at U_w = 40, length 4, 40
            nodes: its χ 2.8 % high and the iteration stalls; with the band, 32 sweeps and χ within
            the DSMC's error).
        tol: iteration tolerance, max|Φ(X) − X| ≤ tol · max|X| (relative sweep residual).
        max_iter: sweep budget of one steady solve.
        anderson: Anderson window (differences kept).
        gmres_tol, gmres_restart, gmres_maxiter: the linear solves of the implicit derivatives.
        margin: the velocity grids are designed for the temperature range of a pilot solve widened
            by this factor (T_lo / margin, T_hi · margin).
        pilot_tol: tolerance of the pilot solve that designs the grids.
        refine: the coarser grid of the error estimate has cells, vx, vy divided by ``refine``
            (rounded; vy kept even).
        members_per_call: ensemble members solved together by one call of the compiled program
            (``vmap``); more members are solved in several calls (memory: each member keeps its
            Anderson history, 2·anderson states).
        fast_compile: compile without XLA's backend optimisation (about half the compile time,
            about twice the run time: for tiny grids, tests and quick looks); used by
            :func:`~jaxcouette.kinetic.solve_couette` only (XLA options need a top-level ``jit``,
            and :func:`~jaxcouette.kinetic.bulk_observables` is meant to be traced by the caller).
    """

    cells: int = 120
    vx: int = 44
    vy: int = 56
    cutoff: float = 6.0
    cluster: float = 6.0
    vx_band: tuple = (4.0, 2.5)
    tol: float = 1e-10
    max_iter: int = 3000
    anderson: int = 8
    gmres_tol: float = 1e-11
    gmres_restart: int = 60
    gmres_maxiter: int = 20
    margin: float = 1.12
    pilot_tol: float = 1e-5
    refine: float = 1.5
    members_per_call: int = 8
    fast_compile: bool = False

    def __post_init__(self):
        scalar("cells", self.cells, 8, integer=True)
        scalar("vx", self.vx, 4, integer=True)
        v = scalar("vy", self.vy, 4, integer=True)
        if v % 2:
            raise ValueError(f"vy must be an even integer >= 4 (vy/2 nodes per half-range), got {show(self.vy)}")
        scalar("cutoff", self.cutoff, 3.0)
        scalar("cluster", self.cluster, 1.0)
        if self.vx_band is not None:
            if not (isinstance(self.vx_band, tuple) and len(self.vx_band) == 2):
                raise ValueError(f"vx_band must be None or a pair (k, r), got {show(self.vx_band)}")
            scalar("vx_band[0]", self.vx_band[0], 0.0, lo_open=True)
            scalar("vx_band[1]", self.vx_band[1], 1.0)
        scalar("tol", self.tol, 0.0, 1e-2, lo_open=True)
        scalar("max_iter", self.max_iter, 1, integer=True)
        scalar("anderson", self.anderson, 1, integer=True)
        scalar("gmres_tol", self.gmres_tol, 0.0, 1e-2, lo_open=True)
        scalar("gmres_restart", self.gmres_restart, 1, integer=True)
        scalar("gmres_maxiter", self.gmres_maxiter, 1, integer=True)
        scalar("margin", self.margin, 1.0)
        scalar("pilot_tol", self.pilot_tol, 0.0, 1e-1, lo_open=True)
        scalar("refine", self.refine, 1.0, lo_open=True)
        scalar("members_per_call", self.members_per_call, 1, integer=True)
        if not isinstance(self.fast_compile, bool):
            raise ValueError(f"fast_compile must be True or False, got {show(self.fast_compile)}")

    def coarser(self) -> "Discretisation":
        """The discretisation of the error estimate (every resolution divided by ``refine``)."""
        r = self.refine
        vy = max(4, 2 * int(round(self.vy / (2 * r))))
        return dataclasses.replace(self, cells=max(8, int(round(self.cells / r))), vx=max(4, int(round(self.vx / r))),
                                   vy=vy)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def compiler_options(self):
        """XLA options of the compiled programs (see ``fast_compile``)."""
        return {"xla_backend_optimization_level": 0} if self.fast_compile else None


#: coarse grids for quick looks (γ to ~3e-3, χ to ~2e-3 at length 8, U_w = 20; compiled without
#: XLA's backend optimisation)
FAST = Discretisation(cells=52, vx=32, vy=24, fast_compile=True)
#: the default: γ to ~1e-3, χ to ~1e-4 at length 8, U_w = 20 (benchmarks/kinetic_accuracy.py)
DEFAULT = Discretisation()
#: fine grids for reference values (γ to ~3e-4, χ to ~1e-5 at length 8, U_w = 20)
FINE = Discretisation(cells=204, vx=64, vy=90)


def _seq(name, v, lo=None):
    a = np.asarray(v, dtype=float)
    if a.ndim > 1:
        raise ValueError(f"{name} must be a number or a 1-d sequence (ensemble members), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {show(v)}")
    if lo is not None and np.any(a <= lo):
        bad = a if a.ndim == 0 else a[np.argmax(a <= lo)]
        raise ValueError(f"{name} must lie in ({lo:g}, inf), got {show(bad.item() if np.ndim(bad) == 0 else bad)}")
    return a


def walls_from_keywords(*, wall_speed=None, wall_temperature=1.0, wall_temperature_lower=None,
                        wall_temperature_upper=None, wall_velocity_lower=None, wall_velocity_upper=None):
    """Per-wall (x-velocity, temperature) arrays of the package's wall keywords: returns
    ``(u_lower, u_upper, T_lower, T_upper)`` (numpy, each a scalar or a 1-d member array).

    ``wall_speed`` U: the walls move at −U/2 and +U/2 unless both wall velocities are given; then
    ``wall_speed`` is optional and, if given, must equal upper − lower (ValueError naming both).
    Temperatures must be > 0 (ValueError naming the keyword)."""
    T = _seq("wall_temperature", wall_temperature, 0.0)
    T_lo = T if wall_temperature_lower is None else _seq("wall_temperature_lower", wall_temperature_lower, 0.0)
    T_hi = T if wall_temperature_upper is None else _seq("wall_temperature_upper", wall_temperature_upper, 0.0)
    given = (wall_velocity_lower is not None, wall_velocity_upper is not None)
    if all(given):
        u_lo = _seq("wall_velocity_lower", wall_velocity_lower)
        u_hi = _seq("wall_velocity_upper", wall_velocity_upper)
        if wall_speed is not None:
            U = _seq("wall_speed", wall_speed)
            if not np.allclose(np.broadcast_to(U, np.broadcast_shapes(U.shape, u_lo.shape, u_hi.shape)),
                               u_hi - u_lo, rtol=1e-12, atol=1e-12):
                raise ValueError(f"wall_speed = {show(wall_speed)} must equal wall_velocity_upper - "
                                 f"wall_velocity_lower = {show(wall_velocity_upper)} - {show(wall_velocity_lower)}")
    else:
        if wall_speed is None:
            raise ValueError("wall_speed is required (the relative speed of the walls), unless both "
                             "wall_velocity_lower and wall_velocity_upper are given")
        U = _seq("wall_speed", wall_speed)
        u_lo = -0.5 * U if wall_velocity_lower is None else _seq("wall_velocity_lower", wall_velocity_lower)
        u_hi = 0.5 * U if wall_velocity_upper is None else _seq("wall_velocity_upper", wall_velocity_upper)
    return u_lo, u_hi, T_lo, T_hi
