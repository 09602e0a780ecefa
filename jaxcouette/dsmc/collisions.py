r"""Collision operators of the DSMC, behind one interface (the scene's ``collisions=`` choice).

An operator is a frozen (hashable) object with

* ``name``; ``event_columns = (normals, exponentials, uniforms)``: the random numbers one
  *collision event* consumes (a row of the per-step event table, see :mod:`jaxcouette.dsmc.step`);
* ``init_aux(key, n, dtype)``: its per-particle state (``SpeciesState.aux``) at the start;
* ``max_rows(scene)``: the largest event table the run loop may grow to;
* ``event_rate(scene, params, species)``: a host-side estimate of the events per particle and
  step (sizes the event tables; the run loop grows them when used, and an overflow is redone
  exactly, so the estimate affects speed only);
* ``collide(scene, params, moments, views, tables) -> Collided``: the velocity change of the
  collision stage for all species at once, from the cell moments (:class:`CellMoments`, one per
  species, float64) and the particles (:class:`SpeciesView`: velocities in the moment frame, cell
  indices, positions, aux), using rows of the per-species event ``tables``;
* ``nu_coefficient(scene, params)``: the preset's gas collision frequency ν2 (docs/theory.md §2) divided
  by n2 T2^{1/2} in simulation units (what the measurement's scaled coordinate ds = ν2 dy uses), and
  ``nu0_coefficient(scene, params)``: the same for ν0 = p/η0 (η0 the elastic hard-sphere viscosity).

Species 0 is the gas; species 1.. are tracer impurities (never acting on the gas). Two operators:

* ``"bgk"`` (:class:`BGKDrag`): the kinetic model of docs/theory.md §1 as simulated in §9.2;
* ``"hard_spheres"`` (:class:`HardSpheres`): smooth inelastic hard spheres, the Boltzmann equation
  (gas–gas, Bird's no-time-counter scheme per cell) and the Boltzmann–Lorentz equation (tracer–gas
  collisions that change only the tracer). Pairs are drawn from the particles *sorted by cell*, in
  *rounds*: round r processes the r-th candidate of every cell at once (cells are disjoint, so the
  candidates of one round never share a particle; within a cell the candidates are sequential, as
  in Bird's scheme). The candidates of a step use Σ_c M_c rows of the event table (candidate k of
  cell c: row O_c + k); a step that needs more overflows and the run loop redoes the chunk with a
  larger table, bit-identical to an unbounded one (the same exact fallback as the BGK tables).
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple, Tuple

import jax
import jax.numpy as jnp
import numpy as np

from .params import reference_temperature

__all__ = ["CellMoments", "SpeciesView", "Collided", "BGKDrag", "HardSpheres", "OPERATORS",
           "HS_CROSS_SECTION", "HS_MIN_PARTICLES_PER_CELL", "event_draws"]

#: Gas–gas cross-section π σ² in simulation units (m2 = 1, mean gas density 1): the hard-sphere mean
#: free path λ = 1/(√2 π n σ²) is then √2 at n = 1, the same as the BGK gas's (2T/m)^{1/2}/ν2
#: (``scene.MEAN_FREE_PATH``), so lengths in mean free paths mean the same for both operators.
HS_CROSS_SECTION = 0.5

#: The fewest particles per collision cell (of every species) a hard-sphere scene accepts.
HS_MIN_PARTICLES_PER_CELL = 10


class CellMoments(NamedTuple):
    """Cell moments of one species (float64): particle count, number density n (relative to the
    species' mean density, so for the gas in simulation units),
    flow velocity u (C, 3) in the moment frame, temperature T = (m/3N_c) Σ|v − u|² (1/N_c
    estimator)."""

    count: Any
    n: Any
    u: Any
    T: Any


class SpeciesView(NamedTuple):
    """Particles of one species as the collision stage sees them: velocities ``c`` (N, 3) in the
    moment frame, cell index ``cell`` (N,) of the moment grid, operator state ``aux`` (N,), and
    positions ``y`` (N,) (an operator may bin them on its own collision grid)."""

    c: Any
    cell: Any
    aux: Any
    y: Any = None


class Collided(NamedTuple):
    """Output of ``collide``: new frame velocities and aux per species, and the event-table rows
    used per species (``events``, int32 (S,); more than the table size means an overflow)."""

    c: Tuple
    aux: Tuple
    events: Any


def event_draws(table, mask):
    """Random rows for the particles where ``mask`` holds: the k-th flagged particle reads row k.

    Rows depend only on (key, step, species, row), not on the table size, so a run whose table
    overflowed (count > rows) is redone with a larger table and gives exactly the same numbers.
    Returns (rows (N, columns), count)."""
    rank = jnp.cumsum(mask.astype(jnp.int32)) - 1
    count = rank[-1] + 1 if mask.shape[0] else jnp.zeros((), jnp.int32)
    return table[jnp.clip(rank, 0, table.shape[0] - 1)], count


def _gather(cols, cell, dtype):
    """Per-particle copies of per-cell columns (C, k) -> (N, k) in the particle dtype."""
    return jnp.take(jnp.concatenate(cols, axis=1), cell, axis=0).astype(dtype)


@dataclasses.dataclass(frozen=True)
class BGKDrag:
    r"""BGK relaxation + inelastic drag of the kinetic model (docs/theory.md §1, §9.2, symmetric split).

    Gas: half drag :math:`\mathbf c\leftarrow\mathbf u_c+(\mathbf c-\mathbf u_c)e^{-\zeta_c h/4}`,
    relaxation, half drag, :math:`\zeta_c = z\nu_c`, :math:`\nu_c = n_c T_c^{1/2}`. Relaxation by an
    exponential *collision clock* per particle (``aux``): decreased by :math:`\nu_c h`, the particle
    is redrawn from the cell Maxwellian :math:`\mathbf u_c + (T_c^{mid}/m)^{1/2}\mathbf N` when it
    crosses 0 and gets a fresh Exp(1) clock — by memorylessness exactly "replace with probability
    :math:`1-e^{-\nu_c h}` every step", with random numbers only for replaced particles. No
    per-cell conservation fix-up (§9.2.3); Lees–Edwards: box-global exact conservation (§9.6).
    Impurity: rate :math:`\bar\nu_{12}=\beta(\chi_c)\nu_c`, reference Maxwellian :math:`f_{12}`
    (:math:`\mathbf u_{12}, T_{12}` of §1.2 from the cell values at the collision midpoint), drag
    :math:`\zeta_{12} = z_1(\chi_c)\nu_c` relative to :math:`\mathbf u_{1,c}`, the laws of the
    scene's model.

    Time centring. The gas's ν_c (hence ζ_c and the relaxation rate) is evaluated at the midpoint
    of the stage, :math:`\nu_c = n_c (T_c e^{-\zeta_0 h/2})^{1/2}` with the predictor
    :math:`\zeta_0 = z n_c T_c^{1/2}` (at the pre-drag T_c it was O(Δt): the USF's a off by
    +0.06 % at Δt = 0.01, ``benchmarks/chi_centring_meanfield.py``). The impurity stage
    (half drag – relaxation – half drag): the laws β(χ), z1(χ)
    and the reference temperature T12 change with T1 during the stage, so they are evaluated at its
    midpoint (after the first half drag and half of the relaxation): a predictor with the laws at
    the start of the stage, χ0 = T1/T2, gives :math:`T_1^c = T_\infty + (T_1^a - T_\infty)
    e^{-\beta_0\nu_c k h/2}` (:math:`T_1^a = T_1e^{-z_{1,0}\nu_c h/2}`, :math:`k = 2\mu_{12}\mu_{21}`,
    :math:`T_\infty = T_2^{mid} + m_2|\mathbf u_1-\mathbf u_2|^2/6`, the fixed point of the moving
    target), then β, z1 at χ_c = T1^c/T2^mid and T12 at the midpoint of the relaxation with
    those laws. Error O(Δt²) per unit time, like the rest of the symmetric step (evaluating them at
    T1(pre-drag)/T2^mid, with T12 frozen at the start of the relaxation, was O(Δt)).
    ``uncentred_species``: impurity species (1, 2, ...) kept on that old O(Δt) rule — only to
    measure the effect of the centring side by side in one gas (``benchmarks/chi_centring.py``).
    """

    name: str = "bgk"
    event_columns: Tuple[int, int, int] = (3, 1, 0)
    uncentred_species: Tuple[int, ...] = ()

    def init_aux(self, key, n, dtype):
        return jax.random.exponential(key, (n,), dtype)

    def max_rows(self, scene):
        """Largest useful event table: one relaxation per particle and step."""
        return max(scene.species_particles)

    def nu_coefficient(self, scene, params):
        """ν2/(n2 T2^{1/2}) = 1: simulation units are built on the model's own ν2 (c = 1)."""
        return np.ones(np.shape(params.alpha))

    def nu0_coefficient(self, scene, params):
        """ν0/(n2 T2^{1/2}) = 16√π/(5K(1+α)) for a preset model (ν2 = (1+α)K n d²(T/m)^{1/2},
        ν0 = p/η0 = (16/5) n d² (πT/m)^{1/2})."""
        return _nu0_over_nu(scene, params)

    def event_rate(self, scene, params, species):
        """Relaxation probability per step from ν = T*^{1/2} at unit density, T* the
        :func:`~jaxcouette.dsmc.params.reference_temperature` (walls: T_w + U_w²/48; Lees–Edwards:
        the initial temperature). It only sizes the event tables."""
        nu = np.sqrt(reference_temperature(scene, params))
        if species > 0:
            j = species - 1
            a, a12 = np.asarray(params.alpha), np.asarray(params.alpha12)[..., j]
            mu, om = np.asarray(params.mass_ratio)[..., j], np.asarray(params.size_ratio)[..., j]
            nu = nu * (1 + a12) / (1 + a) * ((1 + om) / 2) ** 2 * np.sqrt((1 + 2.0 / mu) / 2)
        return -np.expm1(-nu * np.asarray(params.dt, dtype=float))

    def collide(self, scene, params, moments, views, tables):
        h = params.dt
        drag = scene.drag
        model = scene.collision_model
        g, gv = moments[0], views[0]
        dtype = gv.c.dtype
        nu2 = g.n * jnp.sqrt(g.T)
        if drag:  # nu2 at the stage midpoint T2 e^{-zeta h/2} (predictor; nu2 ∝ T2^{1/2}): O(dt^2)
            nu2 = nu2 * jnp.exp(-model.z(params.alpha) * nu2 * h / 4.0)
            zeta = model.z(params.alpha) * nu2
            f2 = jnp.exp(-zeta * h / 4.0)
            T2mid = g.T * jnp.exp(-zeta * h / 2.0)
        else:
            f2, T2mid = jnp.ones_like(g.T), g.T
        P = _gather([g.u, jnp.sqrt(T2mid)[:, None], (nu2 * h)[:, None], f2[:, None]], gv.cell, dtype)
        uc, sT, nuh, f = P[:, :3], P[:, 3], P[:, 4], P[:, 5]
        c = gv.c
        if drag:
            c = uc + (c - uc) * f[:, None]
        if scene.lees_edwards:
            mom0 = jnp.mean(c, 0)
            e0 = jnp.sum(((c - mom0) ** 2).astype(jnp.float64))
        c, clock, n_ev = _relax(c, gv.aux, uc, sT, nuh, tables[0])
        if scene.lees_edwards:
            # box-global exact conservation of the peculiar energy; the mean peculiar velocity is
            # reset to 0 (the imposed flow shear·y is the exact homogeneous state; a nonzero <c_y>
            # would otherwise make <c_x> drift linearly through the shear streaming)
            mom1 = jnp.mean(c, 0)
            e1 = jnp.sum(((c - mom1) ** 2).astype(jnp.float64))
            c = (c - mom1) * jnp.sqrt(e0 / e1).astype(dtype)
        if drag:
            c = uc + (c - uc) * f[:, None]
        cs, auxs, events = [c], [clock], [n_ev]

        mu12_all = params.mass_ratio / (1.0 + params.mass_ratio)
        for j in range(1, len(views)):
            i, iv = moments[j], views[j]
            mu = params.mass_ratio[j - 1]
            mu12, mu21 = mu12_all[j - 1], 1.0 - mu12_all[j - 1]
            ok = i.count >= 2
            u1 = jnp.where(ok[:, None], i.u, g.u)
            du = u1 - g.u
            k12 = 2.0 * mu12 * mu21
            T_inf = T2mid + jnp.sum(du * du, 1) / 6.0  # fixed point of T1 under the moving target T12

            def rates(chi):
                return model.rates(chi, alpha=params.alpha, alpha12=params.alpha12[j - 1],
                                   mass_ratio=mu, size_ratio=params.size_ratio[j - 1])[:2]

            def ratio(Ta, Tb):
                return jnp.where(Tb > 0, Ta / jnp.maximum(Tb, 1e-300), 1.0)

            def mid_relaxation(T1a, beta):  # mean T1 after half of the relaxation (moving target)
                return T_inf + (T1a - T_inf) * jnp.exp(-beta * nu2 * k12 * h / 2.0)

            def half_drag(T1, z1):
                return T1 * jnp.exp(-z1 * nu2 * h / 2.0) if drag else T1

            centred = j not in self.uncentred_species
            if centred:
                T1 = jnp.where(ok, i.T, g.T)
                beta0, z10 = rates(ratio(T1, g.T))  # predictor: the laws at the start of the stage
                beta, z1 = rates(ratio(mid_relaxation(half_drag(T1, z10), beta0), T2mid))
            else:  # the old O(dt) rule, for side-by-side measurements only
                T1 = jnp.where(ok, i.T, T2mid)
                beta, z1 = rates(ratio(T1, T2mid))
            if drag:
                zeta12 = z1 * nu2
                f1 = jnp.exp(-zeta12 * h / 4.0)
                T1mid = T1 * jnp.exp(-zeta12 * h / 2.0)
            else:
                f1, T1mid = jnp.ones_like(T1), T1
            T1r = mid_relaxation(T1mid, beta) if centred else T1mid  # where the target is evaluated
            T12 = jnp.maximum(T1r + k12 * (T_inf - T1r), 0.0)
            u12 = mu12 * u1 + mu21 * g.u
            P1 = _gather([u1, u12, jnp.sqrt(T12 / mu)[:, None], (beta * nu2 * h)[:, None], f1[:, None]],
                         iv.cell, dtype)
            uc1, u12c, sT1, nuh1, ff1 = P1[:, :3], P1[:, 3:6], P1[:, 6], P1[:, 7], P1[:, 8]
            c1 = iv.c
            if drag:
                c1 = uc1 + (c1 - uc1) * ff1[:, None]
            c1, clock1, n1 = _relax(c1, iv.aux, u12c, sT1, nuh1, tables[j])
            if drag:
                c1 = uc1 + (c1 - uc1) * ff1[:, None]
            cs.append(c1)
            auxs.append(clock1)
            events.append(n1)
        return Collided(tuple(cs), tuple(auxs), jnp.stack(events).astype(jnp.int32))


def _relax(c, clock, uc, sT, nuh, table):
    """Exponential-clock BGK replacement around (uc, sT) per particle. Returns c, clock, count."""
    clock = clock - nuh
    mask = clock <= 0.0
    d, count = event_draws(table, mask)
    c = jnp.where(mask[:, None], uc + sT[:, None] * d[:, :3], c)
    clock = jnp.where(mask, d[:, 3], clock)
    return c, clock, count


def _preset(scene):
    """The scene's model as a preset-family member (needs K: a CollisionModel)."""
    model = scene.collision_model
    if not hasattr(model, "K"):
        raise ValueError(f"model: this needs a collision-frequency preset ('gk', 'viscosity' or a "
                         f"CollisionModel) with a constant K, got {model.name!r}")
    return model


def _nu0_over_nu(scene, params):
    """16√π/(5K(1+α)); numpy for host values, traced inside a program (the HCS step)."""
    K = _preset(scene).K
    alpha = params.alpha if isinstance(params.alpha, jax.Array) else np.asarray(params.alpha, dtype=float)
    return 16.0 * math.sqrt(math.pi) / (5.0 * K * (1.0 + alpha))


def _layout(cell, C):
    """Particles sorted by cell: (order (N,), count (C,) int32, start (C,) int32).

    One sort of the packed int64 keys cell·2³² + index (ties broken by index, as a stable argsort;
    about 4× faster than ``jnp.argsort(stable=True)`` on CPU)."""
    n = cell.shape[0]
    key = cell.astype(jnp.int64) * (2 ** 32) + jnp.arange(n, dtype=jnp.int64)
    order = (jnp.sort(key) & (2 ** 32 - 1)).astype(jnp.int32)
    count = jax.ops.segment_sum(jnp.ones(cell.shape, jnp.int32), cell, num_segments=C)
    start = jnp.cumsum(count) - count
    return order, count, start


def _cell_max(x, cell, C):
    """Per-cell maximum of ``x`` >= 0 (0 in empty cells)."""
    return jnp.maximum(jax.ops.segment_max(x, cell, num_segments=C), 0.0)


def _pick(u, n):
    """floor(u·n) clipped to [0, n − 1] (uniform integer in 0..n−1 for u uniform in [0, 1))."""
    return jnp.clip(jnp.floor(u * n).astype(jnp.int32), 0, jnp.maximum(n - 1, 0))


def _impact(g, u_cos, u_phi):
    r"""(g·σ̂)σ̂ for a hard-sphere impact direction σ̂ drawn with density ∝ (ĝ·σ̂)θ(ĝ·σ̂) on the
    sphere: cos θ = √u (θ the angle to ĝ), azimuth 2πu'. Returns ((C, 3), |g| (C,))."""
    gn = jnp.sqrt(jnp.sum(g * g, axis=-1))
    gh = g / jnp.where(gn > 0, gn, 1.0)[:, None]
    a = jnp.where((jnp.abs(gh[:, 0]) < 0.9)[:, None], jnp.array([1.0, 0.0, 0.0], g.dtype),
                  jnp.array([0.0, 1.0, 0.0], g.dtype))
    e1 = jnp.cross(a, gh)
    e1 = e1 / jnp.sqrt(jnp.maximum(jnp.sum(e1 * e1, -1), 1e-30))[:, None]
    e2 = jnp.cross(gh, e1)
    ct = jnp.sqrt(u_cos)
    st = jnp.sqrt(jnp.maximum(1.0 - u_cos, 0.0))
    phi = (2.0 * math.pi) * u_phi
    sig = ct[:, None] * gh + (st * jnp.cos(phi))[:, None] * e1 + (st * jnp.sin(phi))[:, None] * e2
    return (gn * ct)[:, None] * sig, gn


@dataclasses.dataclass(frozen=True)
class HardSpheres:
    r"""Smooth inelastic hard spheres: DSMC of the Boltzmann (gas) and Boltzmann–Lorentz (tracer)
    equations, Bird's no-time-counter (NTC) scheme per collision cell.

    Collision rule (g = v1 − v2, σ̂ the unit vector between the centres at contact, g·σ̂ > 0):

    .. math::

        \mathbf v_1' = \mathbf v_1 - \frac{m_2}{m_1+m_2}(1+\alpha)(\mathbf g\cdot\hat\sigma)\hat\sigma,
        \qquad
        \mathbf v_2' = \mathbf v_2 + \frac{m_1}{m_1+m_2}(1+\alpha)(\mathbf g\cdot\hat\sigma)\hat\sigma,

    at rate σ_{12}² (g·σ̂) per pair and solid angle (total π σ_{12}² g). Gas–gas: α, equal masses;
    tracer–gas: α12, μ = m1/m2, σ12 = (σ1 + σ2)/2 = (1 + ω)σ2/2, and only the tracer moves (the gas
    never sees the tracers, and its random rows are its own).

    Units: m2 = 1, mean gas density 1, π σ2² = :data:`HS_CROSS_SECTION` = 1/2, so the mean free path
    λ = 1/(√2 π n σ2²) = √2 (the BGK value, ``MEAN_FREE_PATH``); the elastic collision frequency is
    n π σ² ⟨g⟩ = 2 n (T/πm)^{1/2} ≈ 1.128 n T^{1/2}. The scene's ``model`` does not enter the
    trajectory: it fixes only how results are reduced (:meth:`nu_coefficient`).

    NTC per cell c with N_c gas particles and density n_c = N_c C/N (per step h):
    M_c = ⌊½ N_c (N_c − 1)(C/N) π σ² g_max,c h + U⌋ candidate pairs (U uniform: unbiased rounding),
    each a uniformly chosen pair of distinct particles of the cell, accepted with probability
    |g|/g_max,c; the impact direction is drawn from the hard-sphere law (cos θ = √U about ĝ). Tracer
    species j: M_c = ⌊N1_c N2_c (C/N2) π σ12² g_max,c h + U⌋ (tracer, gas) candidates. The majorant is
    g_max,c = 2 max_i |c_i − u_c| (gas) and max|c1 − u_c| + max|c2 − u_c| (tracer; u_c the gas cell
    mean): a strict bound of every pair's relative speed at the start of the step. A collision of
    the same step can make a particle faster than that bound (rare; such a pair is then accepted
    with probability 1 instead of |g|/g_max, the only approximation of the scheme besides Δt and the
    cell size). The tracer collides with the gas velocities at the start of the step.

    Collision cells (:meth:`collision_cells`): the scene's ``cells`` slabs in y (walls: the moment
    cells; Lees–Edwards: the moments stay box-global), each split into up to 8 sub-slabs of ≳ 50
    gas particles. Candidate k of cell c reads event-table row
    O_c + k with O_c = Σ_{c'<c} M_{c'} (row c, column 5 is the rounding uniform of cell c), so the
    random numbers depend only on (key, step, species, row) and the state, and the table size
    changes nothing but speed.
    """

    name: str = "hard_spheres"
    event_columns: Tuple[int, int, int] = (0, 0, 6)

    def init_aux(self, key, n, dtype):
        return jnp.zeros((n,), dtype)

    def max_rows(self, scene):
        """Largest event table: 64 candidate rows per particle of the largest species (candidates
        per cell grow as N_c²: dense cells near cold walls need more rounds than particles/cell)."""
        return 64 * max(scene.species_particles)

    def nu_coefficient(self, scene, params):
        """Preset ν2/(n2 T2^{1/2}) = (1 + α) K σ2² (m2 = 1, σ2² = π⁻¹ HS_CROSS_SECTION)."""
        K = _preset(scene).K
        return (1.0 + np.asarray(params.alpha, dtype=float)) * K * HS_CROSS_SECTION / math.pi

    def nu0_coefficient(self, scene, params):
        """ν0/(n2 T2^{1/2}) = (16/5) σ2² π^{1/2} (ν0 = p/η0, η0 = (5/16σ²)(mT/π)^{1/2})."""
        return np.full(np.shape(params.alpha), 16.0 * HS_CROSS_SECTION / (5.0 * math.sqrt(math.pi)))

    def event_rate(self, scene, params, species):
        """Rows per particle: C × (1.2 × the candidates of a cell at the mean density with
        g_max ≈ 8 (T*/m)^{1/2}, T* as for BGK, + 3). Tables grow when used up; this only sizes
        the first ones (a table much too large costs random numbers every step)."""
        C = scene.cells
        N = scene.species_particles[species]
        T = reference_temperature(scene, params)
        h = np.asarray(params.dt, dtype=float)
        ng = scene.particles / C
        if species == 0:
            cands = 0.5 * ng * HS_CROSS_SECTION * 8.0 * np.sqrt(T) * h
        else:
            j = species - 1
            mu = np.asarray(params.mass_ratio)[..., j]
            om = np.asarray(params.size_ratio)[..., j]
            g = 4.0 * np.sqrt(T) * (1.0 + np.sqrt(1.0 / mu))
            cands = (N / C) * HS_CROSS_SECTION * ((1 + om) / 2) ** 2 * g * h
        return C * (1.2 * cands + 3.0) / N

    def collision_cells(self, scene):
        """Collision cells: each of the scene's ``cells`` split into k = min(8, ⌊N/(50·cells)⌋)
        (at least 1) equal slabs, so that a collision cell holds ≳ 50 gas particles on average.
        Smaller collision cells only sharpen the spatial resolution of the pairing; they cut the
        candidate rounds (∝ particles per cell) and so the cost."""
        k = max(1, min(8, scene.particles // (50 * scene.cells)))
        return scene.cells * k

    def collide(self, scene, params, moments, views, tables):
        C = self.collision_cells(scene)
        h = params.dt
        gv = views[0]
        dtype = gv.c.dtype
        if C != (1 if scene.lees_edwards else scene.cells):
            L = params.length.astype(gv.y.dtype)
            cells = [jnp.clip(jnp.floor((v.y + L / 2) * (C / L)).astype(jnp.int32), 0, C - 1)
                     for v in views]
        else:
            cells = [v.cell for v in views]
        N2 = scene.particles
        order2, count2, start2 = _layout(cells[0], C)
        c2 = gv.c
        # gas cell mean (float64) and the largest peculiar speed per cell
        s2 = jax.ops.segment_sum(c2.astype(jnp.float64), cells[0], num_segments=C)
        u = s2 / jnp.maximum(count2, 1).astype(jnp.float64)[:, None]
        sp2 = jnp.sqrt(jnp.sum((c2 - jnp.take(u, cells[0], axis=0).astype(dtype)) ** 2, axis=1))
        smax2 = _cell_max(sp2, cells[0], C)
        n2c = count2.astype(jnp.float64)
        S = HS_CROSS_SECTION
        x = 0.5 * n2c * (n2c - 1.0) * (C / N2) * S * (2.0 * smax2.astype(jnp.float64)) * h
        c_new, used = _ntc_rounds(
            c2, c2, order2, count2, start2, order2, count2, start2, x, 2.0 * smax2,
            tables[0], C, (1.0 + params.alpha) / 2.0, True)
        cs, auxs, events = [c_new], [gv.aux], [used]
        for j in range(1, len(views)):
            iv = views[j]
            order1, count1, start1 = _layout(cells[j], C)
            sp1 = jnp.sqrt(jnp.sum((iv.c - jnp.take(u, cells[j], axis=0).astype(dtype)) ** 2, axis=1))
            smax1 = _cell_max(sp1, cells[j], C)
            om = params.size_ratio[j - 1]
            S12 = S * ((1.0 + om) / 2.0) ** 2
            x1 = count1.astype(jnp.float64) * n2c * (C / N2) * S12 * (smax1 + smax2).astype(jnp.float64) * h
            mu21 = 1.0 / (1.0 + params.mass_ratio[j - 1])
            c1, used1 = _ntc_rounds(
                iv.c, c2, order1, count1, start1, order2, count2, start2, x1, smax1 + smax2,
                tables[j], C, mu21 * (1.0 + params.alpha12[j - 1]), False)
            cs.append(c1)
            auxs.append(iv.aux)
            events.append(used1)
        return Collided(tuple(cs), tuple(auxs), jnp.stack(events).astype(jnp.int32))


def _ntc_rounds(ca, cb, order_a, count_a, start_a, order_b, count_b, start_b, x, gmax, table, C,
                factor, same):
    """:func:`_ntc_rounds_one`; an ensemble (``vmap``) runs its members' rounds one member after the
    other (``lax.map``), each with its own number of rounds. (Batched, the round loop ran the largest
    count of any member for every member, each round as wide as the ensemble: a 5-member ensemble
    of the ``compare`` command, whose hottest member needs ~30x the rounds of its coolest, cost
    2.4x its members run one by one.) The same arithmetic per member: the same bits."""
    args = (ca, cb, order_a, count_a, start_a, order_b, count_b, start_b, x, gmax, table,
            jnp.asarray(factor))
    return _rounds_program(C, same)(*args)


@functools.lru_cache(maxsize=None)
def _rounds_program(C, same):
    @jax.custom_batching.custom_vmap
    def rounds(*args):
        return _ntc_rounds_one(*args, C=C, same=same)

    @rounds.def_vmap
    def rounds_batched(axis_size, in_batched, *args):
        batched = [a for a, b in zip(args, in_batched) if b]

        def member(xs):
            it = iter(xs)
            return _ntc_rounds_one(*(next(it) if b else a for a, b in zip(args, in_batched)), C=C, same=same)

        return jax.lax.map(member, batched), (True, True)

    return rounds


def _ntc_rounds_one(ca, cb, order_a, count_a, start_a, order_b, count_b, start_b, x, gmax, table, factor,
                    *, C, same):
    r"""NTC candidate rounds between species a (updated) and b (its partners; ``same``: a = b,
    gas–gas, both partners updated, pairs of distinct particles).

    ``x`` (C,) expected candidates per cell, ``gmax`` (C,) majorants, ``factor`` the momentum
    factor: Δv_a = −factor (g·σ̂)σ̂ (and +factor (g·σ̂)σ̂ for b when ``same``). Candidate k of
    cell c reads row O_c + k, O_c = Σ_{c' < c} M_{c'} (columns 0–4); row c, column 5 is the rounding
    uniform of cell c. Returns the new velocities of a and the rows used (Σ_c M_c, at least C)."""
    dtype = ca.dtype
    R = table.shape[0]
    Na = ca.shape[0]
    first = jnp.take(table, jnp.arange(C), axis=0, mode="clip")
    ok = (count_a >= 2) if same else ((count_a >= 1) & (count_b >= 1))
    M = jnp.where(ok, jnp.floor(x + first[:, 5].astype(jnp.float64)), 0.0).astype(jnp.int32)
    offset = jnp.cumsum(M) - M
    used = jnp.maximum(jnp.sum(M), C)
    n_rounds = jnp.max(M)
    gmax = gmax.astype(dtype)
    fac = jnp.asarray(factor).astype(dtype)
    cnt_a = count_a
    cnt_b = count_b - 1 if same else count_b

    def round_(r, c):
        rows = jnp.take(table, jnp.clip(offset + r, 0, R - 1), axis=0)
        active = (r < M) & (offset + r < R)
        ka = _pick(rows[:, 0], cnt_a)
        kb = _pick(rows[:, 1], cnt_b)
        if same:
            kb = kb + (kb >= ka).astype(jnp.int32)
        ia = jnp.take(order_a, jnp.clip(start_a + ka, 0, Na - 1))
        ib = jnp.take(order_b, jnp.clip(start_b + kb, 0, order_b.shape[0] - 1))
        va = jnp.take(c, ia, axis=0)
        vb = jnp.take(c if same else cb, ib, axis=0)
        dv, gn = _impact(va - vb, rows[:, 3], rows[:, 4])
        acc = active & (rows[:, 2] * gmax < gn)
        dv = fac * dv
        c = c.at[jnp.where(acc, ia, Na)].set(va - dv, mode="drop")
        if same:
            c = c.at[jnp.where(acc, ib, Na)].set(vb + dv, mode="drop")
        return c

    return jax.lax.fori_loop(0, n_rounds, round_, ca), used


#: The collision operators a :class:`~jaxcouette.dsmc.scene.Scene` can declare.
OPERATORS = {"bgk": BGKDrag(), "hard_spheres": HardSpheres()}
