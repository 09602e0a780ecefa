r"""One DSMC time step, generic over species and collision operators (docs/theory.md §9.2).

One step of length :math:`h = \Delta t` (Strang splitting, written with the two half-streams of
consecutive steps merged, so the stored positions are those of the collision phase):

1. bin every species into cells (``scene.cells`` equal cells across the channel; Lees–Edwards: one
   box-global cell, velocities relative to the imposed flow ``shear_rate·y``) and form the cell
   moments :math:`n_c, \mathbf u_c, T_c = (m/3N_c)\sum|\mathbf v-\mathbf u_c|^2` (the ``1/N_c``
   estimator makes the BGK relaxation conserve momentum and energy *on average*, exactly);
2. the collision stage of the scene's operator (:mod:`jaxcouette.dsmc.collisions`) for all species;
3. sampling steps: the per-cell raw moment sums before and after the collision stage are averaged
   (equal to the step-boundary state to second order in h);
4. free streaming over h; diffuse re-emission at the walls (the rest of the step flown from the
   wall) or Lees–Edwards images (:math:`y\mp L`, :math:`v_x\mp \dot\gamma L`).

Random numbers: the collision and wall events of a step read rows of small per-species *event
tables*; row r of the table of (species s, event kind e) at step t is a function of
(key, t, s, e, r) only (partitionable threefry, :func:`draw_tables`), never of the table size or of
how the run is chunked. The time loop (:mod:`~jaxcouette.dsmc.run`) draws the tables of the next
step at the end of a step and carries them through its loop: a loop carry is materialised, so XLA
cannot fuse the generator into the per-particle gather of the rows (which recomputed it N times).

Homogeneous cooling (``Scene.hcs``): after the step, all velocities are rescaled about the gas mean
velocity back to the gas energy before the step, and the step's HCS observables are formed
(:func:`hcs_rescale`; the physics is in :mod:`jaxcouette.dsmc.hcs`).

Public pieces: :func:`init_state`, :func:`draw_tables`, :func:`step_with_tables` and
:func:`advance` (what the time loop runs), :func:`single_step` (one step from a state, for
inspection and tests), :func:`accumulators` (what a sampling step adds to the block sums), :func:`table_budgets`.
"""
from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple, Optional, Tuple

import jax
import jax.numpy as jnp
import numpy as np

from .collisions import CellMoments, SpeciesView, event_draws
from .params import reference_temperature

__all__ = ["SpeciesState", "State", "StepOutput", "init_state", "table_budgets", "grow_budgets",
           "table_caps", "draw_tables", "step_with_tables", "advance", "hcs_rescale", "hcs_columns",
           "accumulators", "single_step", "as_key"]

WALL_COLUMNS = (2, 1, 0)  # wall re-emission: v_x, v_z normals, |v_y| from an exponential


class SpeciesState(NamedTuple):
    """Particles of one species: positions y (N,), velocities v (N, 3), and the collision
    operator's per-particle state ``aux`` (N,) (BGK: the exponential collision clock)."""

    y: Any
    v: Any
    aux: Any


class State(NamedTuple):
    """Simulation state (a pytree): PRNG key, step counter, one :class:`SpeciesState` per species
    (gas first, then the impurities)."""

    key: Any
    step: Any
    species: Tuple[SpeciesState, ...]

    @property
    def gas(self) -> SpeciesState:
        return self.species[0]

    @property
    def impurities(self) -> Tuple[SpeciesState, ...]:
        return self.species[1:]


class StepOutput(NamedTuple):
    """Output of :func:`single_step`: new state, sampled cell sums per species (None unless sampled) and
    the event counts (S, 2) = (collision events, wall events) per species."""

    state: State
    sums: Optional[Tuple]
    counts: Any


def as_key(key):
    """A typed PRNG key from an int seed, a typed key or raw uint32 key data."""
    if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
        return jax.random.key(int(key))
    key = key if isinstance(key, jax.Array) else jnp.asarray(key)
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return key
    return jax.random.wrap_key_data(jnp.asarray(key, jnp.uint32))


# ----------------------------------------------------------------------------------- helpers
def _mass(params, s):
    return 1.0 if s == 0 else params.mass_ratio[s - 1]


def _flow(scene, params, y):
    """Imposed/initial flow u_x(y): the shear flow of a Lees–Edwards box, or the linear profile
    between the two wall velocities (symmetric walls ±U/2: U y/L)."""
    if scene.lees_edwards:
        return params.shear_rate * y
    lo, up = params.wall_velocity_lower, params.wall_velocity_upper
    return (up - lo) * y / params.length + (lo + up) / 2


def _initial_temperature(scene, params, y):
    """Temperature of the initial Maxwellian: the Lees–Edwards initial temperature, or the linear
    profile between the two wall temperatures (both at T: T)."""
    if scene.lees_edwards:
        return params.initial_temperature
    lo, up = params.wall_temperature_lower, params.wall_temperature_upper
    return (lo + up) / 2 + (up - lo) * y / params.length


_BLOCKS = (("1",), ("x", "y", "z"), ("xx", "yy", "zz"), ("xy", "xz", "yz"), ("v2",), ("v2x", "v2y", "v2z"))


def _columns(v, names):
    """Per-particle moment columns ``names`` (see Scene.sample_columns) in float64 -> (N, k).

    Built from (N, 1) and (N, 3) blocks (stacking k separate columns into the minor axis cost ~1.5×
    as much on CPU)."""
    v = v.astype(jnp.float64)
    v2 = jnp.sum(v * v, axis=1, keepdims=True)
    make = {("1",): lambda: jnp.ones_like(v2), ("x", "y", "z"): lambda: v,
            ("xx", "yy", "zz"): lambda: v * v,
            ("xy", "xz", "yz"): lambda: v[:, (0, 0, 1)] * v[:, (1, 2, 2)],
            ("v2",): lambda: v2, ("v2x", "v2y", "v2z"): lambda: v2 * v}
    single = {"1": lambda: jnp.ones_like(v2), "v2": lambda: v2}
    out, i = [], 0
    while i < len(names):
        blk = next((b for b in _BLOCKS if tuple(names[i:i + len(b)]) == b), None)
        if blk is not None:
            out.append(make[blk]())
            i += len(blk)
            continue
        c = names[i]
        if c in single:
            out.append(single[c]())
        elif c.startswith("v2"):
            out.append(v2 * v[:, "xyz".index(c[2])][:, None])
        elif len(c) == 1:
            out.append(v[:, "xyz".index(c)][:, None])
        else:
            out.append((v[:, "xyz".index(c[0])] * v[:, "xyz".index(c[1])])[:, None])
        i += 1
    return jnp.concatenate(out, axis=1)


def _cell_sums(w, idx, cells):
    """Per-cell sums of the rows of ``w`` (N, k) over cell indices ``idx`` -> (cells, k)."""
    if cells == 1:
        return jnp.sum(w, axis=0, keepdims=True)
    return _segment_sum(cells)(w, idx)


@functools.lru_cache(maxsize=None)
def _segment_sum(cells):
    """``segment_sum`` into ``cells`` segments whose batched form (an ensemble under ``vmap``) is one
    flat segment sum over (member, cell) — XLA's batched scatter costs ~30 % more."""

    @jax.custom_batching.custom_vmap
    def seg(w, idx):
        return jax.ops.segment_sum(w, idx, num_segments=cells)

    @seg.def_vmap
    def seg_batched(axis_size, in_batched, w, idx):
        E = axis_size
        w = w if in_batched[0] else jnp.broadcast_to(w, (E,) + w.shape)
        idx = idx if in_batched[1] else jnp.broadcast_to(idx, (E,) + idx.shape)
        flat = (idx + cells * jnp.arange(E, dtype=idx.dtype)[:, None]).reshape(-1)
        out = _segment_sum(E * cells)(w.reshape((-1,) + w.shape[2:]), flat)
        return out.reshape((E, cells) + w.shape[2:]), True

    return seg


_MOMENT_NAMES = ("1", "x", "y", "z", "v2")  # the columns the collision moments come from


def _moments(S, names, mass, n_scale):
    """CellMoments from raw sums (1/N_c temperature estimator)."""
    i = names.index
    cnt = S[:, i("1")]
    nc = jnp.maximum(cnt, 1.0)
    u = jnp.stack([S[:, i("x")], S[:, i("y")], S[:, i("z")]], 1) / nc[:, None]
    e2 = S[:, i("v2")]
    T = jnp.maximum(mass * (e2 / nc - jnp.sum(u * u, 1)) / 3.0, 0.0)
    return CellMoments(cnt, cnt * n_scale, u, T)


def cell_index(scene, params, y):
    """Cell (slab) index of every particle at positions ``y`` (docs/theory.md §9.2)."""
    if scene.ncells == 1:
        return jnp.zeros(y.shape, jnp.int32)
    L = params.length.astype(y.dtype)
    i = jnp.floor((y + L / 2) * (scene.cells / L)).astype(jnp.int32)
    return jnp.clip(i, 0, scene.cells - 1)


def _frame(scene, params, y, v, sign):
    """Lees–Edwards: velocities relative to (sign=-1) / back from (sign=+1) the flow shear·y."""
    if not scene.lees_edwards:
        return v
    return v.at[:, 0].add(sign * params.shear_rate.astype(v.dtype) * y)


# ----------------------------------------------------------------------------------- budgets
def _ladder(x):
    """Table sizes come from a fixed ladder (64·2^(k/2), rounded up to 64) so that similar runs
    share compiled programs."""
    k = max(0, math.ceil(2 * math.log2(max(float(x), 64.0) / 64.0) - 1e-9))
    return int(64 * math.ceil(2 ** (k / 2)))


def table_budgets(scene, params) -> Tuple[int, int]:
    """Rows ``(collision, wall)`` of the per-step event tables (one table of each kind per species,
    all of the same size), estimated on the host from concrete ``params`` (the largest over
    species and ensemble members): mean events · 1.5 + 6σ + 64, on a fixed ladder of sizes. Only
    speed depends on them, never the results (see :func:`draw_tables`)."""
    coll, wall = 1.0, 0.0
    for s, N in enumerate(scene.species_particles):
        coll = max(coll, N * float(np.max(scene.operator.event_rate(scene, params, s))))
        if not scene.lees_edwards:
            m = 1.0 if s == 0 else np.asarray(params.mass_ratio)[..., s - 1]
            T = reference_temperature(scene, params)
            flux = 2 * N / np.asarray(params.length) * np.sqrt(T / (2 * math.pi * m)) * np.asarray(params.dt)
            wall = max(wall, float(np.max(flux)))
    N = max(scene.species_particles)
    caps = table_caps(scene)
    return tuple(min(cap, _ladder(1.5 * x + 6 * math.sqrt(x + 1) + 64)) if x else 1
                 for x, cap in zip((coll, wall), caps))


def grow_budgets(budgets, used, particles, *, caps=None):
    """Budgets grown where the largest use (over species, ``used`` (S, 2)) came within 10 % of the
    size (or overflowed). ``caps``: the largest (collision, wall) tables (default: the most
    particles of a species for both; a hard-sphere scene allows more collision rows, see
    :func:`table_caps`)."""
    N = max(particles)
    caps = (N, N) if caps is None else tuple(caps)
    u = np.max(np.asarray(used), axis=0)
    return tuple(min(cap, _ladder(1.5 * ui + 64)) if ui > 0.9 * b and b < cap else b
                 for b, ui, cap in zip(budgets, u, caps))


def table_caps(scene):
    """Largest event tables (collision, wall) of ``scene``: the operator's ``max_rows(scene)`` (BGK:
    one event per particle at most) and the most particles of a species (wall hits)."""
    N = max(scene.species_particles)
    return (int(scene.operator.max_rows(scene)), N)


# ------------------------------------------------------------------------------- random tables
def _uniform_rows(keys, rows, cols, dtype):
    """(S, rows, cols) uniforms in [0, 1); row r of species s depends on (keys[s], r) only."""
    with jax.threefry_partitionable(True):
        return jax.vmap(lambda k: jax.random.uniform(k, (rows, cols), dtype))(keys)


def _transform(u, n_normal, n_exp):
    """First ``n_normal`` columns -> standard normals (√2 erf⁻¹(2u − 1), as jax.random.normal),
    the next ``n_exp`` -> Exp(1) (−log(1 − u)), the rest stay uniforms in [0, 1)."""
    lo = jnp.nextafter(jnp.asarray(-1.0, u.dtype), jnp.asarray(0.0, u.dtype))
    normal = jnp.sqrt(jnp.asarray(2.0, u.dtype)) * jax.lax.erf_inv(jnp.maximum(2 * u[..., :n_normal] - 1, lo))
    expo = -jnp.log1p(-u[..., n_normal:n_normal + n_exp])
    return jnp.concatenate([normal, expo, u[..., n_normal + n_exp:]], axis=-1)


def draw_tables(scene, budgets, key, step):
    """The event tables of step ``step``: ``(collision (S, rows, cols), wall (S, rows, cols))``.

    Row r of the table of (species s, kind e) depends only on (key, step, s, e, r): partitionable
    threefry is forced locally and every (s, e) has its own key, so a larger table extends a
    smaller one and results never depend on table sizes. One vmapped generator per kind keeps the
    compiled program small."""
    S = len(scene.species)
    k = jax.random.fold_in(key, step)
    keys = jax.vmap(lambda i: jax.random.fold_in(k, i))(jnp.arange(2 * S))
    out = []
    for e, cols in enumerate((scene.operator.event_columns, WALL_COLUMNS)):
        nn, nx, nu = (tuple(cols) + (0,))[:3]
        u = _uniform_rows(keys[e::2], budgets[e], nn + nx + nu, scene.dtype)
        out.append(_transform(u, nn, nx))
    return tuple(out)


# --------------------------------------------------------------------------------- the state
def init_state(scene, params, key) -> State:
    """Initial state of one run (no ensemble axis): uniform density, a Maxwellian around the linear
    flow profile at the linear temperature profile between the walls (symmetric walls: at T_w) or
    at the initial temperature (Lees–Edwards)."""
    key = as_key(key)
    dtype = scene.dtype
    L = params.length
    k0 = jax.random.fold_in(key, 2**31 - 1)
    species = []
    for s, N in enumerate(scene.species_particles):
        ky, kv, kc = jax.random.split(jax.random.fold_in(k0, s), 3)
        m = _mass(params, s)
        y = ((jax.random.uniform(ky, (N,), jnp.float64) - 0.5) * L).astype(dtype)
        T0 = _initial_temperature(scene, params, y.astype(jnp.float64))
        T0 = T0 if scene.lees_edwards else T0[:, None]
        v = jax.random.normal(kv, (N, 3), jnp.float64) * jnp.sqrt(T0 / m)
        if scene.lees_edwards:  # exact zero mean peculiar velocity
            v = v - jnp.mean(v, 0)
        v = v.at[:, 0].add(_flow(scene, params, y.astype(jnp.float64))).astype(dtype)
        species.append(SpeciesState(y, v, scene.operator.init_aux(kc, N, dtype)))
    return State(key=key, step=jnp.zeros((), jnp.int32), species=tuple(species))


def _stream(scene, params, s, sp: SpeciesState, table):
    """Free flight over dt with wall re-emission or Lees–Edwards images. Returns state, count."""
    dt = sp.y.dtype
    h, L = params.dt.astype(dt), params.length.astype(dt)
    y, v = sp.y, sp.v
    yn = y + v[:, 1] * h
    if scene.lees_edwards:
        shift = (yn >= L / 2).astype(dt) - (yn < -L / 2).astype(dt)
        yn = jnp.clip(yn - L * shift, -L / 2, L / 2)
        v = v.at[:, 0].add(-params.shear_rate.astype(dt) * L * shift)
        return sp._replace(y=yn, v=v), jnp.zeros((), jnp.int32)
    top = yn > L / 2
    bot = yn < -L / 2
    hit = top | bot
    d, count = event_draws(table, hit)
    yw = jnp.where(top, L / 2, -L / 2)
    t_rem = (yn - yw) / jnp.where(hit, v[:, 1], 1.0)
    m = _mass(params, s)
    sq_up = jnp.sqrt(params.wall_temperature_upper / m).astype(dt)
    sq_lo = jnp.sqrt(params.wall_temperature_lower / m).astype(dt)
    sq = jnp.where(top, sq_up, sq_lo)  # the wall's own thermal speed (T_w/m)^(1/2)
    u_wall = jnp.where(top, params.wall_velocity_upper.astype(dt), params.wall_velocity_lower.astype(dt))
    vx = u_wall + sq * d[:, 0]
    vz = sq * d[:, 1]
    vy = jnp.where(top, -1.0, 1.0).astype(dt) * sq * jnp.sqrt(2.0 * d[:, 2])
    vnew = jnp.stack([vx, vy, vz], 1)
    v = jnp.where(hit[:, None], vnew, v)
    y = jnp.clip(jnp.where(hit, yw + vy * t_rem, yn), -L / 2, L / 2)
    return sp._replace(y=y, v=v), count


def step_with_tables(scene, params, state: State, tables, sample: bool):
    """One step using the event ``tables`` of ``state.step`` (the time loop's kernel).

    Returns ``(state, sums, counts)``: sums (when ``sample``, else None) is a tuple of (C, k)
    float64 cell sums per species, the average of the pre- and post-collision sums of
    ``scene.sample_columns``; counts (S, 2) int32 are the collision/wall events per species. The
    particles move the same way whether or not the step samples."""
    C = scene.ncells
    cols = scene.sample_columns
    names = _MOMENT_NAMES
    moments, views = [], []
    for s, sp in enumerate(state.species):
        idx = cell_index(scene, params, sp.y)
        c = _frame(scene, params, sp.y, sp.v, -1.0)
        S = _cell_sums(_columns(c, names), idx, C)
        # density of a cell: count · (L/N)/(L/C) (mean density 1 for every species)
        moments.append(_moments(S, names, _mass(params, s), C / scene.species_particles[s]))
        views.append(SpeciesView(c, idx, sp.aux, sp.y))
    coll, wall = tables
    out = scene.operator.collide(scene, params, tuple(moments), tuple(views),
                                 tuple(coll[s] for s in range(len(views))))

    sums = None
    if sample:  # one scatter per species: the pre- and post-collision columns added first
        sums = tuple(_cell_sums(0.5 * (_columns(v.c, cols) + _columns(c, cols)), v.cell, C)
                     for v, c in zip(views, out.c))
    species, counts = [], []
    for s, sp in enumerate(state.species):
        new = SpeciesState(sp.y, _frame(scene, params, sp.y, out.c[s], 1.0), out.aux[s])
        new, n_wall = _stream(scene, params, s, new, wall[s])
        species.append(new)
        counts.append(jnp.stack([out.events[s], n_wall]))
    new_state = State(key=state.key, step=state.step + 1, species=tuple(species))
    return new_state, sums, jnp.stack(counts).astype(jnp.int32)


# ---------------------------------------------------------------------------- homogeneous cooling
def hcs_columns(scene) -> Tuple[str, ...]:
    """Names of the HCS observables of a step of an HCS scene (:func:`hcs_rescale`): ζ*_step,
    ⟨c²⟩ and ⟨c⁴⟩ of the gas, T_j/T_2 of each tracer species j."""
    return ("zeta_star", "c2", "c4") + tuple(f"chi{j}" for j in range(scene.n_impurities))


def _gas_energy(species):
    """Gas mean velocity u2 and the gas peculiar energy Σ|v − u2|² (float64, m2 = 1)."""
    v = species[0].v.astype(jnp.float64)
    u2 = jnp.mean(v, axis=0)
    d = v - u2
    return u2, jnp.sum(d * d)


def hcs_rescale(scene, params, before: State, after: State, sample: bool):
    r"""The scaled homogeneous cooling state (``Scene.hcs``; docs in :mod:`jaxcouette.dsmc.hcs`):
    all velocities of ``after`` (every species) rescaled about the gas mean velocity u2 of
    ``before`` by f = (E_before/E_after)^{1/2}, E the gas peculiar energy. Returns (state, row):
    row (when ``sample``, else None) is (1, k) float64, :func:`hcs_columns` of the step:
    ζ*_step = ln(E_before/E_after)/(Δt ν0), ν0 = p/η0 at T = E_before/(3N) (n = 1), and of the
    rescaled gas ⟨c²⟩, ⟨c⁴⟩ (c = v − u2) and T_j/T2 = m_j⟨|v − u2|²⟩_j/⟨c²⟩."""
    u2, e0 = _gas_energy(before.species)
    _, e1 = _gas_energy(after.species)
    f = jnp.sqrt(e0 / e1)
    new = []
    for sp in after.species:
        v = sp.v.astype(jnp.float64)
        new.append(sp._replace(v=(u2 + (v - u2) * f).astype(sp.v.dtype)))
    state = after._replace(species=tuple(new))
    if not sample:
        return state, None
    N = scene.particles
    T0 = e0 / (3.0 * N)
    nu0 = scene.operator.nu0_coefficient(scene, params)  # ν0/(n T^{1/2})
    zeta = jnp.log(e0 / e1) / (params.dt * nu0 * jnp.sqrt(T0))
    v = new[0].v.astype(jnp.float64) - u2
    c2 = jnp.sum(v * v, axis=1)
    T2 = jnp.mean(c2) / 3.0
    row = [zeta, jnp.mean(c2), jnp.mean(c2 * c2)]
    for s in range(1, len(new)):
        m = params.mass_ratio[s - 1]
        d = new[s].v.astype(jnp.float64) - u2
        row.append(m * jnp.mean(jnp.sum(d * d, axis=1)) / 3.0 / T2)
    return state, jnp.stack(row)[None, :]


def advance(scene, params, state: State, tables, sample: bool):
    """One step of ``scene`` (what the time loop runs): :func:`step_with_tables`, then for an HCS
    scene the rescaling of :func:`hcs_rescale`. Returns ``(state, sums, counts)`` as
    :func:`step_with_tables`; an HCS scene's sums (when ``sample``) end with the (1, k) HCS
    observables of the step."""
    new, sums, counts = step_with_tables(scene, params, state, tables, sample)
    if scene.hcs:
        new, row = hcs_rescale(scene, params, state, new, sample)
        if sample:
            sums = tuple(sums) + (row,)
    return new, sums, counts


def accumulators(scene) -> Tuple[Tuple[str, Tuple[int, int]], ...]:
    """What a sampling step adds to the block sums, in the loop's order: ``(name, (rows, cols))``
    per accumulator — the cell sums of every species (``scene.species`` names, (cells, columns)),
    then (opt-in) the velocity-histogram counts of every species (``hist_<species>``,
    (1, width)), then for an HCS scene its observables (``hcs``, (1, len(hcs_columns)))."""
    out = [(name, (scene.ncells, len(scene.sample_columns))) for name in scene.species]
    if scene.velocity_histograms is not None:
        out += [(f"hist_{name}", (1, scene.velocity_histograms.width)) for name in scene.species]
    if scene.hcs:
        out.append(("hcs", (1, len(hcs_columns(scene)))))
    return tuple(out)


def single_step(scene, params, state: State, *, sample: bool = False, budgets=None) -> StepOutput:
    """One DSMC step of a single run from ``state`` (draws the event tables of ``state.step``).

    ``budgets`` (collision rows, wall rows) default to the largest tables (:func:`table_caps`: every
    particle may have an event; hard spheres: 64 candidates per particle). ``params`` must be
    single-run (no ensemble axis). Composes with ``jit``/``vmap`` (``scene``, ``sample`` and
    ``budgets`` static)."""
    if budgets is None:
        cap, N = table_caps(scene)
        budgets = (cap, 1 if scene.lees_edwards else N)
    p = type(params)(*(jnp.asarray(v, jnp.float64) for v in params))
    tables = draw_tables(scene, budgets, state.key, state.step)
    return StepOutput(*advance(scene, p, state, tables, sample))
