r"""Conservation checks of a kinetic solution (docs/kinetic.md §6).

* **Mass**: the discrete mass flux Σ w v_y ĝ through every cell face (the second-order upwind face
  values of the scheme, the wall emission at the walls) vanishes at the fixed point, and the mean
  density is 1; both to the iteration tolerance.
* **Energy, discrete**: the energy the walls put into the gas (emitted minus leaving energy flux
  at the two wall faces) equals the energy the drag removes, Σ_c Δy (ζ_c/2)(Σ w (V_x² + v_y²) g +
  Σ w h), to the iteration tolerance (the relaxation conserves energy exactly: its target has the
  discrete moments of the cell).
* **Energy, hydrodynamic**: viscous heating −∫P_xy ∂_y u_x dy = collisional cooling
  (3/2)∫ζ p dy + the heat flux through the walls q_y(L/2) − q_y(−L/2), evaluated from the cell
  profiles (centred differences, walls by linear extrapolation): holds to the discretisation error.
"""
from __future__ import annotations

import numpy as np

__all__ = ["balances"]


def _wall_shape(vx, vy, W, u, T, mass):
    G = np.exp(-mass * ((vx[None, :] - u) ** 2 + vy[:, None] ** 2) / (2.0 * T))
    return G / np.sum(W * vy[:, None] * G)


def balances(result, *, member=None, tracer=None):
    """Mass and energy balances of one member and species (``tracer``: None for the gas, else a
    tracer index or mass ratio) of a
    :class:`~jaxcouette.kinetic.KineticResult` (see the module). Returns a dict:

    ``mass_flux_max`` (max over faces of |Σ w v_y ĝ|, relative to Σ w |v_y| ĝ), ``mean_density``,
    ``energy_in`` (walls → species), ``energy_exchanged`` (a tracer's relaxation towards f12, which
    exchanges energy with the gas; 0 for the gas), ``energy_dissipated`` (drag), ``energy_defect``
    = (in + exchanged − dissipated) relative to the energy flux the walls emit, and for the gas ``viscous_heating``, ``cooling``, ``wall_heat_flux``,
    ``heating_defect`` = (heating − cooling − wall flux)/heating."""
    i = result.member_index(member)
    s = result.species_index(tracer)
    X = np.asarray(result.states[0][i] if s == 0 else result.states[1][i, s - 1])
    grid, mass = result.velocity_grid_of(s, i)
    L = float(np.asarray(result.length)[i])
    K = X.shape[2]
    dy = L / K
    vx1, vy1 = grid["vx"], grid["vy"]
    W = grid["wy"][:, None] * grid["wx"][None, :]
    vx = vx1[None, :]
    vy = vy1[:, None]
    u_w = (result.walls["u_lower"][i], result.walls["u_upper"][i])
    T_w = (result.walls["T_lower"][i], result.walls["T_upper"][i])
    # wall emission: each wall re-emits the mass flux leaving through it (the scheme's face values)
    out_g = 1.5 * X[0][:, -1] - 0.5 * X[0][:, -2]  # (2σ, Nh, Nx): σ = 0 leaves at the upper wall
    out_h = 1.5 * X[1][:, -1] - 0.5 * X[1][:, -2]
    leave = np.sum(W * vy * out_g, axis=(-2, -1))
    emis_g = np.stack([leave[1] * _wall_shape(vx1, vy1, W, u_w[0], T_w[0], mass),
                       leave[0] * _wall_shape(vx1, vy1, W, u_w[1], T_w[1], mass)])
    emis_h = np.stack([T_w[0] / mass * emis_g[0], T_w[1] / mass * emis_g[1]])
    # face values in the upwind frame: face f (f = 0..K) of frame σ, counted from that frame's wall
    g = X[0]
    faces = np.empty((2, K + 1) + g.shape[2:])
    faces[:, 0] = emis_g
    faces[:, 1] = 2.0 * g[:, 0] - emis_g
    faces[:, 2:] = 1.5 * g[:, 1:] - 0.5 * g[:, :-1]
    flux = np.sum(W * vy * faces, axis=(-2, -1))  # (2σ, K + 1)
    # physical face p (0 = lower wall) is frame 0's face p and frame 1's face K - p
    net = flux[0] - flux[1][::-1]
    scale = flux[0] + flux[1][::-1]
    mass_flux_max = float(np.max(np.abs(net)) / np.max(scale))
    # moments per physical cell
    gp, gm = X[0, 0], X[0, 1][::-1]
    hp, hm = X[1, 0], X[1, 1][::-1]
    sg = gp + gm
    n = np.sum(W * sg, axis=(-2, -1))
    ux = np.sum(W * vx * sg, axis=(-2, -1)) / n
    uy = np.sum(W * vy * (gp - gm), axis=(-2, -1)) / n
    Vx = vx[None] - ux[:, None, None]
    ex = np.sum(W * Vx * Vx * sg, axis=(-2, -1))
    ey = np.sum(W * vy[None] * vy[None] * sg, axis=(-2, -1))
    eh = np.sum(W * (hp + hm), axis=(-2, -1))
    T = mass * (ex + ey - n * uy * uy + eh) / (3.0 * n)
    mean_density = float(np.mean(n))
    e_of = lambda gf, hf: 0.5 * mass * np.sum(W * vy * ((vx * vx + vy * vy) * gf + hf), axis=(-2, -1))  # noqa: E731
    # frame 0 enters at the lower wall and leaves at the upper one; frame 1 the reverse
    e_emit = e_of(emis_g[0], emis_h[0]) + e_of(emis_g[1], emis_h[1])
    e_in = e_emit - e_of(out_g[0], out_h[0]) - e_of(out_g[1], out_h[1])
    if s == 0:
        z = float(result.system.collision_model.z(float(result.grids["alpha"][i])))
        zeta = z * n * np.sqrt(T)
    else:
        g2 = result.profile(member)
        chi = T / g2["T"]
        t = result.system.tracers[s - 1]
        r = result.system.collision_model.rates(np.asarray(chi), alpha=float(result.grids["alpha"][i]),
                                                alpha12=t.alpha12, mass_ratio=t.mass_ratio, size_ratio=t.size_ratio)
        zeta = np.asarray(r[1]) * g2["n"] * np.sqrt(g2["T"])
    e_drag = float(np.sum(dy * 0.5 * zeta * mass * (ex + ey + eh)))
    e_relax = 0.0
    if s > 0:  # the relaxation exchanges energy with the gas: rate β ν2 (E[f12] − E[f1]) per cell
        mu12 = mass / (1.0 + mass)
        mu21 = 1.0 - mu12
        dux, duy = ux - g2["ux"], uy - g2["uy"]
        T12 = T + 2.0 * mu12 * mu21 * ((g2["T"] - T) + (dux * dux + duy * duy) / 6.0)
        u12x, u12y = mu12 * ux + mu21 * g2["ux"], mu12 * uy + mu21 * g2["uy"]
        lam = np.asarray(r[0]) * g2["n"] * np.sqrt(g2["T"])
        E = lambda TT, a, b: 1.5 * n * TT + 0.5 * mass * n * (a * a + b * b)  # noqa: E731
        e_relax = float(np.sum(dy * lam * (E(T12, u12x, u12y) - E(T, ux, uy))))
    out = {"mass_flux_max": mass_flux_max, "mean_density": mean_density, "energy_in": float(e_in),
           "energy_exchanged": e_relax, "energy_dissipated": e_drag,
           "energy_defect": float((e_in + e_relax - e_drag) / e_emit)}
    if s == 0:
        y = np.asarray(result.profiles["y"])[i]
        prof = result.profile(member)
        Pxy, qy = prof["Pxy"], prof["qy"]
        heating = float(-np.sum(dy * Pxy * np.gradient(ux, y)))
        cooling = float(np.sum(dy * 1.5 * zeta * n * T))
        q_top = qy[-1] + 0.5 * (qy[-1] - qy[-2])
        q_bot = qy[0] - 0.5 * (qy[1] - qy[0])
        wall = float(q_top - q_bot)
        out.update(viscous_heating=heating, cooling=cooling, wall_heat_flux=wall,
                   heating_defect=(heating - cooling - wall) / heating)
    return out
