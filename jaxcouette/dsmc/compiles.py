"""Counting XLA compilations: ``CompileCounter`` (the compile seconds of a DSMC result, and the
"no new program" checks of the tests and benchmarks) is :class:`jaxcouette.programs.ProgramCounter`
(``cc.count`` compilations, ``cc.seconds`` their seconds; traces and lowerings counted too)."""
from __future__ import annotations

from ..programs import ProgramCounter as CompileCounter

__all__ = ["CompileCounter"]
