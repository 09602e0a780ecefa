r"""(a, γ, χ) of the solver as a differentiable, jit-able function of the physical parameters: the
model a fit of DSMC (or experimental) data in finite channels can use (docs/kinetic.md §5).
"""
from __future__ import annotations

__all__ = ["bulk_observables", "design_for"]


def design_for(**kw):
    """Placeholder replaced below."""
    raise NotImplementedError


def bulk_observables(*a, **kw):
    raise NotImplementedError
