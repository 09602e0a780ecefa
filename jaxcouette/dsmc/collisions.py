r"""Collision operators of the DSMC, behind one interface (the scene's ``collisions=`` choice).

An operator is a frozen (hashable) object with

* ``name``; ``event_columns = (normals, exponentials)``: the random numbers one *collision event*
  consumes (a row of the per-step event table, see :mod:`jaxcouette.dsmc.step`);
* ``init_aux(key, n, dtype)``: its per-particle state (``SpeciesState.aux``) at the start;
* ``event_rate(scene, params, species)``: a host-side estimate of the events per particle and
  step (sizes the event tables; the run loop grows them when used, and an overflow is redone
  exactly, so the estimate affects speed only);
* ``collide(scene, params, moments, views, tables) -> Collided``: the velocity change of the
  collision stage for all species at once, from the cell moments (:class:`CellMoments`, one per
  species, float64) and the particles (:class:`SpeciesView`: velocities in the moment frame, cell
  indices, aux), using rows of the per-species event ``tables``.

Species 0 is the gas; species 1.. are tracer impurities (never acting on the gas). Today there is
one operator, ``"bgk"`` (:class:`BGKDrag`, the kinetic model of THEORY.md §1 as simulated in §9.2);
inelastic hard spheres with Bird's NTC per cell (gas) and Boltzmann–Lorentz collisions (tracer)
are the planned second one: they need the same inputs (cell indices to pair particles per cell,
per-event random rows) and return the same outputs.
"""
from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, Tuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["CellMoments", "SpeciesView", "Collided", "BGKDrag", "OPERATORS", "event_draws"]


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
    moment frame, cell index ``cell`` (N,), operator state ``aux`` (N,)."""

    c: Any
    cell: Any
    aux: Any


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
    r"""BGK relaxation + inelastic drag of the kinetic model (THEORY.md §1, §9.2, symmetric split).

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
    """

    name: str = "bgk"
    event_columns: Tuple[int, int] = (3, 1)

    def init_aux(self, key, n, dtype):
        return jax.random.exponential(key, (n,), dtype)

    def event_rate(self, scene, params, species):
        """Relaxation probability per step from ν = T*^{1/2} at unit density, T* = T_w + U_w²/48
        (walls; the measured mean ν of Couette runs with U_w = 7…40 is 1.0–1.5× below it) or the
        initial temperature (Lees–Edwards). It only sizes the event tables."""
        T = params.initial_temperature if scene.lees_edwards else (
            params.wall_temperature + params.wall_speed ** 2 / 48.0)
        nu = np.sqrt(np.asarray(T, dtype=float))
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
        if drag:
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
            T1 = jnp.where(ok, i.T, T2mid)
            u1 = jnp.where(ok[:, None], i.u, g.u)
            chi = jnp.where(T2mid > 0, T1 / jnp.maximum(T2mid, 1e-300), 1.0)
            beta, z1, _ = model.rates(chi, alpha=params.alpha, alpha12=params.alpha12[j - 1],
                                      mass_ratio=mu, size_ratio=params.size_ratio[j - 1])
            if drag:
                zeta12 = z1 * nu2
                f1 = jnp.exp(-zeta12 * h / 4.0)
                T1mid = T1 * jnp.exp(-zeta12 * h / 2.0)
            else:
                f1, T1mid = jnp.ones_like(T1), T1
            du = u1 - g.u
            T12 = jnp.maximum(T1mid + 2.0 * mu12 * mu21 * ((T2mid - T1mid) + jnp.sum(du * du, 1) / 6.0), 0.0)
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


#: The collision operators a :class:`~jaxcouette.dsmc.scene.Scene` can declare.
OPERATORS = {"bgk": BGKDrag()}
