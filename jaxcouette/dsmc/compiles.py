"""Counting XLA compilations: :class:`CompileCounter` (the compile seconds of a DSMC result, and
the "no new program" checks of the tests and benchmarks)."""
from __future__ import annotations

import jax

__all__ = ["CompileCounter"]

_BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"


class CompileCounter:
    """Context manager counting XLA backend compilations (``jax.monitoring`` events) in its body.

    ``with CompileCounter() as cc: ...; cc.count, cc.seconds``. Cache hits of the persistent
    compilation cache are counted too (they are program builds of this process)."""

    def __init__(self):
        self.count = 0
        self.seconds = 0.0

    def _listener(self, event, duration, **kwargs):
        if event == _BACKEND_COMPILE:
            self.count += 1
            self.seconds += duration

    def __enter__(self):
        jax.monitoring.register_event_duration_secs_listener(self._listener)
        return self

    def __exit__(self, *exc):
        jax.monitoring.unregister_event_duration_listener(self._listener)
        return False
