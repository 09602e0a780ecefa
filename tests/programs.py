"""Compiled programs shared by several test modules.

Compilation dominates the cost of the suite, so the transforms every module needs (jit, vmap,
forward-mode derivatives of the solvers) are built once here, at fixed batch lengths, and reused:
each compiles once per session. The inputs are padded to the fixed length with a valid point and the
outputs cut back, so a test passes any number of points up to the length.
"""
import jax
import jax.numpy as jnp
import numpy as np

import jaxcouette as jc

N_GAS = 8
N_IMP = 24
GAS_OUT = ("gamma", "eta", "N", "M", "kappa", "phi", "a_c")
IMP_OUT = ("chi", "eta1", "N1", "M1")


def _pad(n_max, *arrays, fill):
    arrays = [np.atleast_1d(np.asarray(x, dtype=float)) for x in arrays]
    n = max(x.size for x in arrays)
    assert n <= n_max, f"at most {n_max} points per call, got {n}"
    out = []
    for x, f in zip(arrays, fill):
        x = np.broadcast_to(x, (n,))
        out.append(jnp.asarray(np.concatenate([x, np.full(n_max - n, f)])))
    return n, out


def _cut(tree, n):
    return jax.tree_util.tree_map(lambda x: x[:n], tree)


# ------------------------------------------------------------------------------------------ gas
_gas_jit = jax.jit(lambda a, al: jc.solve_gas(a, alpha=al, errors="nan"))
_gas_vmap = jax.jit(jax.vmap(lambda a, al: jc.solve_gas(a, alpha=al, errors="nan")))


def _gas_vector(a, al):
    s = jc.solve_gas(a, alpha=al, errors="nan")
    v = jnp.stack([getattr(s, k) for k in GAS_OUT])
    return v, v


_gas_jac = jax.jit(jax.vmap(jax.jacfwd(_gas_vector, argnums=(0, 1), has_aux=True)))


def gas(a, alpha):
    """jit(solve_gas) on up to N_GAS points (a, alpha broadcast)."""
    n, args = _pad(N_GAS, a, alpha, fill=(1.0, 0.5))
    return _cut(_gas_jit(*args), n)


def gas_vmapped(a, alpha):
    """jit(vmap(solve_gas on one point)) on up to N_GAS points."""
    n, args = _pad(N_GAS, a, alpha, fill=(1.0, 0.5))
    return _cut(_gas_vmap(*args), n)


def gas_derivatives(a, alpha):
    """Per point: values (n, 7), d/da (n, 7), d/dalpha (n, 7) of GAS_OUT by forward mode."""
    n, args = _pad(N_GAS, a, alpha, fill=(1.0, 0.5))
    (da, dal), val = _gas_jac(*args)
    return np.asarray(val)[:n], np.asarray(da)[:n], np.asarray(dal)[:n]


# ------------------------------------------------------------------------------------- impurity
_imp_jit = jax.jit(lambda a, al, al12, mu, om: jc.solve_impurity(a, alpha=al, alpha12=al12, mass_ratio=mu,
                                                                 size_ratio=om, errors="nan"))


def _imp_vector(a, al, al12, mu, om):
    s = jc.solve_impurity(a, alpha=al, alpha12=al12, mass_ratio=mu, size_ratio=om, errors="nan")
    v = jnp.stack([getattr(s, k) for k in IMP_OUT])
    return v, v


_imp_jac = jax.jit(jax.vmap(jax.jacfwd(_imp_vector, argnums=(0, 1, 2, 3, 4), has_aux=True)))


def impurity(a, alpha=0.5, alpha12=None, mu=2.0, omega=1.0):
    """jit(solve_impurity) on up to N_IMP points (all arguments broadcast)."""
    n, args = _pad(N_IMP, a, alpha, alpha if alpha12 is None else alpha12, mu, omega,
                   fill=(1.0, 0.5, 0.5, 2.0, 1.0))
    return _cut(_imp_jit(*args), n)


def impurity_derivatives(a, alpha=0.5, alpha12=None, mu=2.0, omega=1.0):
    """Per point: values (n, 4) of IMP_OUT and their derivatives in (a, alpha, alpha12, mu, omega):
    a tuple of five (n, 4) arrays, by forward mode (up to 8 points)."""
    n, args = _pad(8, a, alpha, alpha if alpha12 is None else alpha12, mu, omega, fill=(1.0, 0.5, 0.5, 2.0, 1.0))
    jac, val = _imp_jac(*args)
    return np.asarray(val)[:n], tuple(np.asarray(j)[:n] for j in jac)
