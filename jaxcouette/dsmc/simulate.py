r"""The DSMC time loop (THEORY.md §9.2), jitted in chunks.

One step of length :math:`h = \Delta t` (Strang splitting, written with the two half-streams of
consecutive steps merged, so the stored positions are those of the collision phase):

1. bin particles into cells (``cells`` equal cells across the channel; Lees–Edwards: one box-global
   cell, velocities relative to the imposed flow ``shear_rate·y``) and form the cell moments
   :math:`n_c, \mathbf u_c, T_c = (m/3N_c)\sum|\mathbf v-\mathbf u_c|^2` (the ``1/N_c`` estimator
   makes the relaxation conserve momentum and energy *on average*, exactly);
2. gas: half drag :math:`\mathbf v\leftarrow\mathbf u_c+(\mathbf v-\mathbf u_c)e^{-\zeta_c h/4}`, BGK
   relaxation, half drag. Relaxation: each particle carries an exponential "collision clock"
   :math:`E\sim\mathrm{Exp}(1)`, decreased by :math:`\nu_c h` each step; when it falls to 0 the
   particle is redrawn from the cell Maxwellian :math:`\mathbf u_c + (T_c^{mid}/m)^{1/2}\mathbf N`
   and gets a fresh clock. By memorylessness this is exactly "replace with probability
   :math:`1-e^{-\nu_c h}` independently every step", but needs random numbers only for the replaced
   particles. **No per-cell conservation fix-up of the replaced group** (the bias of §9.2.3);
   Lees–Edwards: box-global exact conservation (harmless, §9.6);
3. impurity (if declared): the same with rate :math:`\bar\nu_{12}=\beta(\chi_c)\nu_{2,c}`,
   reference Maxwellian :math:`f_{12}` (:math:`\mathbf u_{12}, T_{12}` of §1.2 from the cell values)
   and drag :math:`\zeta_{12}=z_1(\chi_c)\nu_{2,c}` relative to :math:`\mathbf u_{1,c}`,
   :math:`\chi_c = T_{1,c}/T_{2,c}`; the laws :math:`\beta, z_1` are the preset's
   (:mod:`jaxcouette.presets`). Impurities never modify the gas;
4. sampling steps: the per-cell raw moment sums before and after the collision stage are averaged
   (this equals the step-boundary state to second order in h);
5. free streaming over h; diffuse re-emission at the walls (remaining sub-step flown from the wall)
   or Lees–Edwards images (:math:`y\mp L`, :math:`v_x\mp \dot\gamma L`).

Random numbers: every step uses ``fold_in(key, step)``; the replacement and wall velocities come
from small tables (sizes adapted between chunks, overflow handled exactly by a fallback branch),
so cost is O(N) per step with only a few random numbers per *event*. The same key and arguments give
bit-identical results.
"""
from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from functools import partial
from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from ..models import get_model
from .._validate import scalar
from .scene import Scene, Walls, LeesEdwards

__all__ = ["SpeciesState", "State", "SimulationResult", "init_state", "simulate", "load_result"]


class SpeciesState(NamedTuple):
    """Particles of one species: positions y (N,), velocities v (N, 3), collision clocks (N,)."""

    y: jax.Array
    v: jax.Array
    clock: jax.Array


class State(NamedTuple):
    """Simulation state (a pytree). ``impurity`` is None when the scene has no tracer."""

    key: jax.Array
    step: jax.Array
    gas: SpeciesState
    impurity: Optional[SpeciesState]


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------

def _as_key(key):
    if isinstance(key, (int, np.integer)):
        return jax.random.key(int(key))
    key = jnp.asarray(key) if not isinstance(key, jax.Array) else key
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return key
    return jax.random.wrap_key_data(key.astype(jnp.uint32))


def _dtype():
    from .._config import check_float64

    check_float64()
    return jnp.zeros(()).dtype


def _species_params(scene: Scene, which: str):
    """Static (N, mass, thermal-wall speed) of a species."""
    if which == "gas":
        return scene.gas.particles, 1.0
    return scene.impurity.particles, float(scene.impurity.mass_ratio)


def _flow(scene: Scene, y):
    """Imposed/initial flow u_x(y)."""
    b = scene.boundary
    if isinstance(b, Walls):
        return b.wall_speed * y / b.length
    return b.shear_rate * y


def init_state(scene: Scene, key) -> State:
    """Initial state: uniform density, Maxwellian at T_w (or T_0) around a linear flow profile."""
    dt = _dtype()
    key = _as_key(key)
    b = scene.boundary
    T0 = b.wall_temperature if isinstance(b, Walls) else b.initial_temperature
    L = b.length
    k0, kg, ki = jax.random.split(jax.random.fold_in(key, 2**31 - 1), 3)

    def make(k, N, m):
        ky, kv, kc = jax.random.split(k, 3)
        y = jax.random.uniform(ky, (N,), dt, -L / 2, L / 2)
        v = jax.random.normal(kv, (N, 3), dt) * math.sqrt(T0 / m)
        if isinstance(b, LeesEdwards):  # exact zero mean peculiar velocity
            v = v - jnp.mean(v, 0)
        v = v.at[:, 0].add(_flow(scene, y))
        clock = jax.random.exponential(kc, (N,), dt)
        return SpeciesState(y, v, clock)

    gas = make(kg, scene.gas.particles, 1.0)
    imp = None
    if scene.impurity is not None:
        imp = make(ki, scene.impurity.particles, float(scene.impurity.mass_ratio))
    return State(key=key, step=jnp.zeros((), jnp.int32), gas=gas, impurity=imp)


def _columns(v, names):
    """Stack per-particle moment columns ``names`` (see Scene.sample_columns) -> (N, k)."""
    vx, vy, vz = v[:, 0], v[:, 1], v[:, 2]
    out = []
    v2 = None
    for c in names:
        if c == "1":
            out.append(jnp.ones_like(vx))
        elif c in ("x", "y", "z"):
            out.append(v[:, "xyz".index(c)])
        elif len(c) == 2 and c[0] in "xyz":
            out.append(v[:, "xyz".index(c[0])] * v[:, "xyz".index(c[1])])
        elif c == "v2":
            v2 = vx * vx + vy * vy + vz * vz if v2 is None else v2
            out.append(v2)
        elif c.startswith("v2"):
            v2 = vx * vx + vy * vy + vz * vz if v2 is None else v2
            out.append(v2 * v[:, "xyz".index(c[2])])
        else:  # pragma: no cover
            raise ValueError(c)
    return jnp.stack(out, axis=1)


def _cell_sums(w, idx, cells):
    if cells == 1:
        return jnp.sum(w, axis=0, keepdims=True)
    return jax.ops.segment_sum(w, idx, num_segments=cells)


def _collision_names(sample_cols):
    """Columns needed for the collision moments, merged with the sampled ones."""
    names = list(sample_cols)
    for c in ("1", "x", "y", "z"):
        if c not in names:
            names.append(c)
    if not all(c in names for c in ("xx", "yy", "zz")):
        names.append("v2")
    return tuple(names)


def _basic_moments(S, names, m):
    """(count, u (C,3), T (C,)) from raw sums with the 1/N_c temperature estimator."""
    i = names.index
    cnt = S[:, i("1")]
    nc = jnp.maximum(cnt, 1.0)
    u = jnp.stack([S[:, i("x")], S[:, i("y")], S[:, i("z")]], 1) / nc[:, None]
    if "v2" in names:
        e2 = S[:, i("v2")]
    else:
        e2 = S[:, i("xx")] + S[:, i("yy")] + S[:, i("zz")]
    T = jnp.maximum(m * (e2 / nc - jnp.sum(u * u, 1)) / 3.0, 0.0)
    return cnt, u, T


_TABLE_SPECS = ((3, 1), (3, 1), (2, 1), (2, 1))  # (normals, exponentials): coll gas/imp, wall gas/imp


def _gen(k, n, n_normal, n_exp, dt):
    ka, kb = jax.random.split(k)
    return jnp.concatenate([jax.random.normal(ka, (n, n_normal), dt),
                            jax.random.exponential(kb, (n, n_exp), dt)], axis=1)


def _step_keys(key, step):
    """Per-step keys: 4 table keys and 4 fallback keys (coll gas/imp, wall gas/imp)."""
    ks = jax.random.split(jax.random.fold_in(key, step), 8)
    return ks[:4], ks[4:]


def _gen_tables(budgets, key, step, dt):
    """Random tables of step ``step`` (generated one step ahead and carried through the loop, so
    XLA cannot fuse the generator into the per-particle gather, which would recompute it N times)."""
    tk, _ = _step_keys(key, step)
    return tuple(_gen(tk[i], budgets[i], *_TABLE_SPECS[i], dt) for i in range(4))


def _event_draws(table, fallback_key, mask):
    """Per-particle random numbers for the (few) particles where ``mask`` holds.

    The k-th flagged particle (k = rank) reads row k of the pre-drawn ``table``; if more particles
    are flagged than the table has rows, a fallback branch draws for all particles (exact, slow).
    Returns (draws (N, columns), count).
    """
    N = mask.shape[0]
    budget, ncol = table.shape
    rank = jnp.cumsum(mask.astype(jnp.int32)) - 1
    count = rank[-1] + 1
    d = table[jnp.clip(rank, 0, budget - 1)]

    def overflow(d):
        full = _gen(fallback_key, N, ncol - 1, 1, table.dtype)
        return jnp.where((rank >= budget)[:, None], full, d)

    d = jax.lax.cond(count > budget, overflow, lambda d: d, d)
    return d, count


# ----------------------------------------------------------------------------------------------
# one step
# ----------------------------------------------------------------------------------------------

def _frame_velocity(scene, sp: SpeciesState):
    """Velocity in the frame where moments are taken (Lees–Edwards: relative to shear·y)."""
    if scene.lees_edwards:
        return sp.v.at[:, 0].add(-scene.boundary.shear_rate * sp.y)
    return sp.v


def _lab_velocity(scene, y, c):
    if scene.lees_edwards:
        return c.at[:, 0].add(scene.boundary.shear_rate * y)
    return c


def _cell_index(scene, y):
    if scene.cells == 1 or scene.lees_edwards:
        return jnp.zeros(y.shape, jnp.int32)
    L = scene.boundary.length
    i = jnp.floor((y + L / 2) * (scene.cells / L)).astype(jnp.int32)
    return jnp.clip(i, 0, scene.cells - 1)


def _ncells(scene):
    return 1 if scene.lees_edwards else scene.cells


def _relax(c, clock, uc, sT, nuh, table, fkey):
    """Exponential-clock BGK replacement around (uc, sT) per particle. Returns c, clock, count."""
    clock = clock - nuh
    mask = clock <= 0.0
    d, count = _event_draws(table, fkey, mask)
    c = jnp.where(mask[:, None], uc + sT[:, None] * d[:, :3], c)
    clock = jnp.where(mask, d[:, 3], clock)
    return c, clock, count


def _stream(scene, sp: SpeciesState, m, table, fkey):
    """Free flight over dt with wall re-emission or Lees–Edwards images. Returns state, count."""
    h = scene.dt
    b = scene.boundary
    L = b.length
    y, v = sp.y, sp.v
    yn = y + v[:, 1] * h
    if isinstance(b, LeesEdwards):
        top = yn >= L / 2
        bot = yn < -L / 2
        shift = top.astype(y.dtype) - bot.astype(y.dtype)
        yn = yn - L * shift
        v = v.at[:, 0].add(-b.shear_rate * L * shift)
        yn = jnp.clip(yn, -L / 2, L / 2)
        return sp._replace(y=yn, v=v), jnp.zeros((), jnp.int32)
    top = yn > L / 2
    bot = yn < -L / 2
    hit = top | bot
    d, count = _event_draws(table, fkey, hit)
    yw = jnp.where(top, L / 2, -L / 2)
    t_rem = (yn - yw) / jnp.where(hit, v[:, 1], 1.0)
    s = math.sqrt(b.wall_temperature / m)
    vx = jnp.where(top, b.wall_speed / 2, -b.wall_speed / 2) + s * d[:, 0]
    vz = s * d[:, 1]
    vy = jnp.where(top, -1.0, 1.0) * s * jnp.sqrt(2.0 * d[:, 2])
    ynew = yw + vy * t_rem
    vnew = jnp.stack([vx, vy, vz], 1)
    v = jnp.where(hit[:, None], vnew, v)
    y = jnp.clip(jnp.where(hit, ynew, yn), -L / 2, L / 2)
    return sp._replace(y=y, v=v), count


def _step(scene: Scene, tables, state: State, sample: bool):
    """One DSMC step using the pre-drawn random ``tables`` of this step.

    Returns (state, sums or None, counts (4,))."""
    h = scene.dt
    L = scene.boundary.length
    C = _ncells(scene)
    dy = L / C
    z = scene.z
    sample_cols = scene.sample_columns
    names = _collision_names(sample_cols) if sample else ("1", "x", "y", "z", "v2")
    _, fk = _step_keys(state.key, state.step)
    counts = []
    out_sums = {}

    # ---------------- gas ----------------
    g = state.gas
    Ng = scene.gas.particles
    idx = _cell_index(scene, g.y)
    c = _frame_velocity(scene, g)
    S = _cell_sums(_columns(c, names), idx, C)
    cnt, u2, T2 = _basic_moments(S, names, 1.0)
    n2 = cnt * (L / Ng) / dy
    nu2 = n2 * jnp.sqrt(T2)
    if scene.has_gas_drag:
        zeta = z * nu2
        f2 = jnp.exp(-zeta * h / 4.0)
        T2mid = T2 * jnp.exp(-zeta * h / 2.0)
    else:
        f2 = jnp.ones_like(T2)
        T2mid = T2
    tab = jnp.concatenate([u2, jnp.sqrt(T2mid)[:, None], (nu2 * h)[:, None], f2[:, None]], 1)
    P = tab[idx]
    uc, sT, nuh, f = P[:, :3], P[:, 3], P[:, 4], P[:, 5]
    if scene.has_gas_drag:
        c = uc + (c - uc) * f[:, None]
    if scene.lees_edwards:
        mom0 = jnp.mean(c, 0)
        e0 = jnp.sum((c - mom0) ** 2)
    c, clock, cnt_c = _relax(c, g.clock, uc, sT, nuh, tables[0], fk[0])
    if scene.lees_edwards:
        # box-global exact conservation of the peculiar energy; the mean peculiar velocity is
        # reset to 0 (the imposed flow shear·y is the exact homogeneous state; a nonzero <c_y>
        # would otherwise make <c_x> drift linearly through the shear streaming)
        mom1 = jnp.mean(c, 0)
        e1 = jnp.sum((c - mom1) ** 2)
        c = (c - mom1) * jnp.sqrt(e0 / e1)
    if scene.has_gas_drag:
        c = uc + (c - uc) * f[:, None]
    counts.append(cnt_c)
    if sample:
        Spost = _cell_sums(_columns(c, sample_cols), idx, C)
        k = len(sample_cols)
        out_sums["gas"] = 0.5 * (S[:, :k] + Spost)
    gas = SpeciesState(g.y, _lab_velocity(scene, g.y, c), clock)

    # ---------------- impurity ----------------
    imp = state.impurity
    if scene.impurity is not None:
        mu = float(scene.impurity.mass_ratio)
        N1 = scene.impurity.particles
        model = get_model(scene.gas.model)
        idx1 = _cell_index(scene, imp.y)
        c1 = _frame_velocity(scene, imp)
        S1 = _cell_sums(_columns(c1, names), idx1, C)
        cnt1, u1, T1 = _basic_moments(S1, names, mu)
        ok = cnt1 >= 2
        T1 = jnp.where(ok, T1, T2mid)
        u1 = jnp.where(ok[:, None], u1, u2)
        chi = T1 / jnp.maximum(T2mid, 1e-300)
        chi = jnp.where(T2mid > 0, chi, 1.0)
        beta, z1, _ = model.rates(chi, alpha=scene.gas.alpha, alpha12=scene.alpha12,
                                  mass_ratio=mu, size_ratio=float(scene.impurity.size_ratio))
        nu12 = beta * nu2
        if scene.has_impurity_drag:
            zeta12 = z1 * nu2
            f1 = jnp.exp(-zeta12 * h / 4.0)
            T1mid = T1 * jnp.exp(-zeta12 * h / 2.0)
        else:
            f1 = jnp.ones_like(T1)
            T1mid = T1
        mu12 = mu / (1.0 + mu)
        mu21 = 1.0 / (1.0 + mu)
        du = u1 - u2
        T12 = T1mid + 2.0 * mu12 * mu21 * ((T2mid - T1mid) + jnp.sum(du * du, 1) / 6.0)
        T12 = jnp.maximum(T12, 0.0)
        u12 = mu12 * u1 + mu21 * u2
        tab1 = jnp.concatenate([u1, u12, jnp.sqrt(T12 / mu)[:, None], (nu12 * h)[:, None], f1[:, None]], 1)
        P1 = tab1[idx1]
        uc1, u12c, sT1, nuh1, ff1 = P1[:, :3], P1[:, 3:6], P1[:, 6], P1[:, 7], P1[:, 8]
        if scene.has_impurity_drag:
            c1 = uc1 + (c1 - uc1) * ff1[:, None]
        c1, clock1, cnt_c1 = _relax(c1, imp.clock, u12c, sT1, nuh1, tables[1], fk[1])
        if scene.has_impurity_drag:
            c1 = uc1 + (c1 - uc1) * ff1[:, None]
        counts.append(cnt_c1)
        if sample:
            S1post = _cell_sums(_columns(c1, sample_cols), idx1, C)
            k = len(sample_cols)
            out_sums["impurity"] = 0.5 * (S1[:, :k] + S1post)
        imp = SpeciesState(imp.y, _lab_velocity(scene, imp.y, c1), clock1)
    else:
        counts.append(jnp.zeros((), jnp.int32))

    # ---------------- streaming ----------------
    gas, cw = _stream(scene, gas, 1.0, tables[2], fk[2])
    counts.append(cw)
    if imp is not None:
        imp, cw1 = _stream(scene, imp, float(scene.impurity.mass_ratio), tables[3], fk[3])
        counts.append(cw1)
    else:
        counts.append(jnp.zeros((), jnp.int32))
    new = State(key=state.key, step=state.step + 1, gas=gas, impurity=imp)
    return new, (out_sums if sample else None), jnp.stack(counts).astype(jnp.int32)


@partial(jax.jit, static_argnums=(0, 1, 4))
def _chunk(scene: Scene, budgets, state: State, n_outer, sample: bool):
    """``n_outer`` groups of ``sample_every`` steps (the last one sampled if ``sample``).

    Returns (state, sums dict species -> (C, k) summed over the sampled steps, max counts (4,)).
    """
    C = _ncells(scene)
    k = len(scene.sample_columns)
    dt = state.gas.v.dtype
    zeros = {sp: jnp.zeros((C, k), dt) for sp in scene.species}
    every = scene.sample_every if sample else 1

    def one(st, tabs, smp):
        st, sums, cnt = _step(scene, tabs, st, smp)
        return st, _gen_tables(budgets, st.key, st.step, dt), sums, cnt

    def plain(i, carry):
        st, tabs, mx = carry
        st, tabs, _, cnt = one(st, tabs, False)
        return st, tabs, jnp.maximum(mx, cnt)

    def outer(i, carry):
        st, tabs, acc, mx = carry
        if every > 1:
            st, tabs, mx = jax.lax.fori_loop(0, every - 1, plain, (st, tabs, mx))
        st, tabs, sums, cnt = one(st, tabs, sample)
        if sample:
            acc = {sp: acc[sp] + sums[sp] for sp in acc}
        return st, tabs, acc, jnp.maximum(mx, cnt)

    mx0 = jnp.zeros((4,), jnp.int32)
    tabs0 = _gen_tables(budgets, state.key, state.step, dt)
    state, _, acc, mx = jax.lax.fori_loop(0, n_outer, outer, (state, tabs0, zeros, mx0))
    return state, acc, mx


# ----------------------------------------------------------------------------------------------
# driver
# ----------------------------------------------------------------------------------------------

@dataclasses.dataclass
class SimulationResult:
    """Output of :func:`simulate`.

    Attributes:
        scene: the :class:`Scene`.
        columns: names of the raw moment columns (``Scene.sample_columns``).
        sums: species -> array (blocks, cells, columns) of per-block raw moment sums (each sampled
            step contributes the average of its pre- and post-collision sums).
        samples_per_block: sampled steps per block.
        steps, transient: total steps run and steps discarded before sampling.
        wall_time: seconds spent in the time loop (compilation included).
        state: final :class:`State` (None after :func:`load_result`).
        key_data: raw uint32 key data of the key used.
        budgets: final random-table sizes (collision gas/impurity, wall gas/impurity).
    """

    scene: Scene
    columns: tuple
    sums: dict
    samples_per_block: int
    steps: int
    transient: int
    wall_time: float
    state: Optional[State] = None
    key_data: Optional[np.ndarray] = None
    budgets: tuple = ()

    @property
    def blocks(self) -> int:
        return next(iter(self.sums.values())).shape[0]

    @property
    def particle_updates(self) -> int:
        n = self.scene.gas.particles + (self.scene.impurity.particles if self.scene.impurity else 0)
        return n * self.steps

    def metadata(self) -> dict:
        import platform

        return {
            "scene": self.scene.to_dict(),
            "columns": list(self.columns),
            "samples_per_block": self.samples_per_block,
            "steps": self.steps,
            "transient": self.transient,
            "wall_time": self.wall_time,
            "budgets": list(self.budgets),
            "key_data": None if self.key_data is None else np.asarray(self.key_data).tolist(),
            "versions": _versions(),
            "platform": platform.platform(),
        }

    def save(self, path) -> None:
        """Save sums + JSON metadata (scene, versions) to ``path`` (.npz)."""
        arrays = {f"sums_{k}": np.asarray(v) for k, v in self.sums.items()}
        np.savez(path, metadata=np.array(json.dumps(self.metadata())), **arrays)


def _versions() -> dict:
    import numpy

    try:
        from importlib.metadata import version

        jc = version("jaxcouette")
    except Exception:
        jc = "unknown"
    return {"jax": jax.__version__, "numpy": numpy.__version__, "jaxcouette": jc,
            "python": sys.version.split()[0]}


def load_result(path) -> SimulationResult:
    """Load a result saved with :meth:`SimulationResult.save` (the particle state is not kept)."""
    with np.load(path, allow_pickle=False) as f:
        meta = json.loads(str(f["metadata"]))
        sums = {k[5:]: np.array(f[k]) for k in f.files if k.startswith("sums_")}
    return SimulationResult(
        scene=Scene.from_dict(meta["scene"]),
        columns=tuple(meta["columns"]),
        sums=sums,
        samples_per_block=meta["samples_per_block"],
        steps=meta["steps"],
        transient=meta["transient"],
        wall_time=meta["wall_time"],
        key_data=None if meta["key_data"] is None else np.asarray(meta["key_data"], np.uint32),
        budgets=tuple(meta["budgets"]),
    )


def _initial_budgets(scene: Scene):
    b = scene.boundary
    T0 = b.wall_temperature if isinstance(b, Walls) else b.initial_temperature
    nuh = math.sqrt(T0) * scene.dt

    def coll(N, rate):
        p = -math.expm1(-rate * nuh)
        return _round_budget(min(N, 2.0 * N * p + 6 * math.sqrt(N * p + 1) + 64))

    bc = coll(scene.gas.particles, 1.0)
    bi = coll(scene.impurity.particles, 1.5) if scene.impurity else 1
    if isinstance(b, Walls):
        def wall(N, m):
            # wall flux n (T/2 pi m)^{1/2} per wall, two walls, density N/L
            f = 2 * (N / b.length) * math.sqrt(b.wall_temperature / (2 * math.pi * m)) * scene.dt
            return _round_budget(min(N, 3.0 * f + 6 * math.sqrt(f + 1) + 64))

        bw = wall(scene.gas.particles, 1.0)
        bwi = wall(scene.impurity.particles, scene.impurity.mass_ratio) if scene.impurity else 1
    else:
        bw = bwi = 1
    return (bc, bi, bw, bwi)


def _round_budget(x):
    x = int(math.ceil(x))
    return max(64, ((x + 255) // 256) * 256) if x > 64 else 64


def _adapt(budgets, mx, scene):
    """Grow tables whose maximal use came within 10 % of their size."""
    Ns = (scene.gas.particles, scene.impurity.particles if scene.impurity else 1,
          scene.gas.particles, scene.impurity.particles if scene.impurity else 1)
    new = []
    for b, m, N in zip(budgets, mx, Ns):
        if b > 1 and m > 0.9 * b and b < N:
            b = min(N, _round_budget(1.5 * m + 64))
        new.append(b)
    return tuple(new)


def simulate(scene: Scene, *, key, steps: int, transient: int = 0, blocks: int = 10,
             state: Optional[State] = None, progress=None, chunk_steps: int = 2000) -> SimulationResult:
    """Run the DSMC of ``scene`` and return the per-block sampled moment sums.

    Args:
        scene: the :class:`Scene` (static: it fixes which effects are compiled in).
        key: PRNG key (int seed or jax key). The same key and arguments give bit-identical results.
        steps: total number of time steps (>= 1), transient included.
        transient: steps run before sampling starts (discarded). The remaining
            ``steps - transient`` are split into ``blocks`` equal blocks whose length is a multiple of
            ``scene.sample_every``; a remainder is added to the transient.
        blocks: number of sampling blocks (time blocks for block-averaged / jackknife error bars).
        state: continue from this state instead of a fresh :func:`init_state`.
        progress: print progress lines to stderr (True/False); None prints only on runs longer than
            about 10 s.
        chunk_steps: steps per jitted call during the transient.

    Returns:
        :class:`SimulationResult`.
    """
    scalar("steps", steps, 1, integer=True)
    scalar("transient", transient, 0, integer=True)
    scalar("blocks", blocks, 1, integer=True)
    scalar("chunk_steps", chunk_steps, 1, integer=True)
    if transient >= steps:
        raise ValueError(f"transient must lie in [0, steps) = [0, {steps}), got {transient}")
    every = scene.sample_every
    block_len = ((steps - transient) // blocks // every) * every
    if block_len == 0:
        raise ValueError(
            f"steps - transient = {steps - transient} is too short for blocks={blocks} blocks of "
            f"sample_every={every} steps; need steps - transient >= {blocks * every}"
        )
    transient = steps - block_len * blocks
    key = _as_key(key)
    if state is None:
        state = init_state(scene, key)
    else:
        state = state._replace(key=key)
    budgets = _initial_budgets(scene)
    t0 = time.perf_counter()
    last = [t0]
    done = [0]

    def report(label):
        now = time.perf_counter()
        el = now - t0
        show = progress if progress is not None else el > 10.0
        if show and (now - last[0] > 5.0 or done[0] == steps or progress is True):
            rate = done[0] / max(el, 1e-9)
            eta = (steps - done[0]) / max(rate, 1e-9)
            n = scene.gas.particles + (scene.impurity.particles if scene.impurity else 0)
            print(f"[dsmc] {label}: step {done[0]}/{steps} ({100 * done[0] / steps:.0f}%), "
                  f"{rate * n:.3g} particle-updates/s, elapsed {el:.0f} s, ETA {eta:.0f} s",
                  file=sys.stderr, flush=True)
            last[0] = now

    # transient: short first chunk so the random tables adapt early
    remaining = transient
    first = True
    while remaining > 0:
        n = min(remaining, 100 if first else chunk_steps)
        first = False
        state, _, mx = _chunk(scene, budgets, state, jnp.int32(n), False)
        budgets = _adapt(budgets, np.asarray(mx), scene)
        remaining -= n
        done[0] += n
        report("transient")
    sums = {sp: [] for sp in scene.species}
    for b in range(blocks):
        state, acc, mx = _chunk(scene, budgets, state, jnp.int32(block_len // every), True)
        budgets = _adapt(budgets, np.asarray(mx), scene)
        for sp in sums:
            sums[sp].append(np.asarray(acc[sp]))
        done[0] += block_len
        report(f"block {b + 1}/{blocks}")
    jax.block_until_ready(state)
    wall = time.perf_counter() - t0
    return SimulationResult(
        scene=scene,
        columns=scene.sample_columns,
        sums={sp: np.stack(v) for sp, v in sums.items()},
        samples_per_block=block_len // every,
        steps=steps,
        transient=transient,
        wall_time=wall,
        state=state,
        key_data=np.asarray(jax.random.key_data(key)),
        budgets=budgets,
    )
