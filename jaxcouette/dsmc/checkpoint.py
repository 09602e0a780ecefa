r"""Restart files (checkpoints) of a DSMC run: what is written, how often, how it is read back.

A checkpoint is an ``.npz`` written atomically (temporary file + rename) at a chunk boundary of the
time loop (:mod:`~jaxcouette.dsmc.run`). It holds the particle state, the block accumulators, the
finished blocks, the schedule position, the event-table sizes, the params, the member keys at step
0, and as JSON the scene (lossless), the schedule and :func:`~jaxcouette.metadata.run_metadata`.
Random numbers depend only on (key, step, species, event, row), so a resumed run ends bit-identical
to the uninterrupted one.

How often: :func:`checkpoint_interval` — ``checkpoint_every_steps=n`` (at the first chunk boundary
after every n steps) and/or ``checkpoint_every_seconds=s`` (after s seconds of wall time; 0: every
chunk); with both, whichever comes first; with neither, every :data:`DEFAULT_SECONDS` seconds. The
older ``checkpoint_every`` accepts only a string naming its unit (``"500 steps"``, ``"300 s"``;
with a FutureWarning naming the new keyword); a plain number there is refused with a ValueError
naming both new keywords (it meant seconds, where restart facilities usually count steps).

Format ``jaxcouette.dsmc.checkpoint/2`` (the per-wall params); files of format ``/1`` (params
``wall_speed``/``wall_temperature``) are read as their symmetric walls.
"""
from __future__ import annotations

import json
import math
import numbers
import os
import warnings
from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from .._validate import scalar
from ..metadata import run_metadata
from .params import Params
from .scene import Scene
from .step import SpeciesState, State, accumulators

__all__ = ["CHECKPOINT_FORMAT", "DEFAULT_SECONDS", "CheckpointInterval", "checkpoint_interval", "Progress",
           "write_checkpoint", "read_checkpoint", "check_same_run", "restore", "Checkpoint", "load_checkpoint",
           "atomic_savez"]

CHECKPOINT_FORMAT = "jaxcouette.dsmc.checkpoint/2"
_READABLE = ("jaxcouette.dsmc.checkpoint/1", CHECKPOINT_FORMAT)
#: seconds between restart files when neither checkpoint_every_steps nor _seconds is given
DEFAULT_SECONDS = 300.0


def atomic_savez(path, **arrays):
    """``np.savez`` to a temporary file beside ``path``, flushed to disk, renamed over ``path``."""
    path = os.fspath(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


# ------------------------------------------------------------------------------------ interval
class CheckpointInterval(NamedTuple):
    """When a restart file is due: every ``steps`` steps and/or every ``seconds`` seconds (None:
    not by that measure; with both, whichever comes first)."""

    steps: Optional[int] = None
    seconds: Optional[float] = None

    def due(self, steps_since: int, seconds_since: float) -> bool:
        return ((self.steps is not None and steps_since >= self.steps)
                or (self.seconds is not None and seconds_since >= self.seconds))


_NEW_KEYWORDS = "checkpoint_every_steps=<n> or checkpoint_every_seconds=<s>"


def _legacy_interval(every):
    """The older ``checkpoint_every``: a string naming its unit, or refused."""
    if isinstance(every, str):
        parts = every.split()
        unit = parts[1] if len(parts) == 2 else None
        try:
            x = float(parts[0]) if parts else math.nan
        except ValueError:
            x = math.nan
        if unit in ("step", "steps") and x >= 1 and x == int(x):
            warnings.warn(f"checkpoint_every={every!r} is deprecated: use checkpoint_every_steps={int(x)}",
                          FutureWarning, stacklevel=4)
            return CheckpointInterval(steps=int(x))
        if unit in ("s", "sec", "seconds") and x >= 0:
            warnings.warn(f"checkpoint_every={every!r} is deprecated: use checkpoint_every_seconds={x:g}",
                          FutureWarning, stacklevel=4)
            return CheckpointInterval(seconds=x)
        raise ValueError(f"checkpoint_every must be a string '<n> steps' or '<x> s', got {every!r}; "
                         f"better: {_NEW_KEYWORDS}")
    if isinstance(every, numbers.Real) or (isinstance(every, np.ndarray) and every.ndim == 0):
        raise ValueError(f"checkpoint_every={every!r} is ambiguous and no longer accepted: a plain number used to mean "
                         f"SECONDS. Give the unit: checkpoint_every_seconds={every!r} (wall time) or "
                         f"checkpoint_every_steps={every!r} (time steps)")
    raise ValueError(f"checkpoint_every must be a string '<n> steps' or '<x> s', got {every!r}; "
                     f"better: {_NEW_KEYWORDS}")


def checkpoint_interval(*, steps=None, seconds=None, legacy=None) -> CheckpointInterval:
    """The interval of ``checkpoint_every_steps=steps`` (integer >= 1) and/or
    ``checkpoint_every_seconds=seconds`` (>= 0; 0: after every chunk) — whichever comes first when
    both are given, every :data:`DEFAULT_SECONDS` s when neither is. ``legacy``: the older
    ``checkpoint_every`` (only a string with its unit; see the module docstring), not together
    with the new keywords. ValueError naming the keyword otherwise."""
    if legacy is not None:
        if steps is not None or seconds is not None:
            raise ValueError("checkpoint_every: give checkpoint_every_steps / checkpoint_every_seconds, not "
                             "together with the older checkpoint_every")
        return _legacy_interval(legacy)
    if steps is not None:
        if isinstance(steps, str):
            raise ValueError(f"checkpoint_every_steps must be an integer >= 1 (steps), got {steps!r}")
        steps = int(scalar("checkpoint_every_steps", steps, 1, integer=True))
    if seconds is not None:
        if isinstance(seconds, str):
            raise ValueError(f"checkpoint_every_seconds must be a number >= 0 (seconds), got {seconds!r}")
        seconds = float(scalar("checkpoint_every_seconds", seconds, 0.0))
    if steps is None and seconds is None:
        seconds = DEFAULT_SECONDS
    return CheckpointInterval(steps, seconds)


# ------------------------------------------------------------------------------------ content
class Progress:
    """Where a run stands (what a checkpoint holds; the time loop advances it): scene, params, the
    schedule ``plan`` (the loop's ``Plan``), the state, the block accumulators ``acc`` (one per
    :func:`~.step.accumulators` entry), the finished blocks, the position (steps done), the
    event-table sizes and the members' key data at step 0 (None: unknown, a continued state)."""

    def __init__(self, scene, params, plan, state, acc, blocks_done, position, budgets, start_key=None):
        self.scene, self.params, self.plan = scene, params, plan
        self.state, self.acc, self.blocks_done = state, acc, blocks_done
        self.position, self.budgets = position, budgets
        self.start_key = start_key


def write_checkpoint(path, run: Progress):
    """Write the restart file of ``run`` to ``path`` (atomically)."""
    scene, plan = run.scene, run.plan
    arrays = {f"params_{k}": np.asarray(v) for k, v in run.params._asdict().items()}
    arrays["key_data"] = np.asarray(jax.random.key_data(run.state.key))
    if run.start_key is not None:
        arrays["start_key_data"] = np.asarray(run.start_key)
    arrays["step"] = np.asarray(run.state.step)
    for s, sp in enumerate(run.state.species):
        for f in SpeciesState._fields:
            arrays[f"s{s}_{f}"] = np.asarray(getattr(sp, f))
    for j in range(len(run.acc)):
        arrays[f"acc{j}"] = np.asarray(run.acc[j])
        if run.blocks_done:
            arrays[f"blocks{j}"] = np.stack([b[j] for b in run.blocks_done])
    info = dict(format=CHECKPOINT_FORMAT, scene=scene.to_dict(), plan=plan._asdict(),
                position=run.position, blocks_done=len(run.blocks_done),
                budgets=list(run.budgets), ensemble=bool(run.params.ensemble_shape))
    meta = run_metadata(**info)
    atomic_savez(path, checkpoint=np.array(json.dumps(meta)), **arrays)


def read_checkpoint(path):
    """(metadata, settings, arrays) of a restart file; ValueError naming the file for anything
    that is not a complete checkpoint (the file is only read, never changed)."""
    try:
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["checkpoint"]))
            arrays = {k: np.array(f[k]) for k in f.files if k != "checkpoint"}
        info = meta["settings"]
    except Exception as e:  # truncated zip, not an npz, missing entries, bad JSON
        raise ValueError(f"{os.fspath(path)}: not a readable jaxcouette DSMC checkpoint "
                         f"({type(e).__name__}: {e}); the file was left untouched") from None
    if not isinstance(info, dict) or info.get("format") not in _READABLE:
        fmt = info.get("format") if isinstance(info, dict) else None
        raise ValueError(f"{os.fspath(path)}: not a jaxcouette DSMC checkpoint (format {fmt!r}); "
                         "the file was left untouched")
    return meta, info, arrays


def _params(arrays) -> Params:
    """The params of a restart file's arrays (format /1: the symmetric walls of its wall_speed,
    wall_temperature)."""
    return Params.from_dict({k[len("params_"):]: v for k, v in arrays.items() if k.startswith("params_")})


def check_same_run(path, scene, params, plan, keys, state):
    """Raise ValueError (naming the file and what differs) unless ``path`` is a checkpoint of the
    run that ``simulate`` was asked to do (same scene, params, schedule, key; not a continued
    state)."""
    where = os.fspath(path)
    _, info, arrays = read_checkpoint(path)
    diff = []
    try:
        if Scene.from_dict(info["scene"]) != scene:
            diff.append("scene")
        filed = _params(arrays)
        for k in Params._fields:
            a, b = np.asarray(getattr(filed, k)), np.asarray(getattr(params, k))
            if a.shape != b.shape or not np.array_equal(a, b):
                diff.append(f"params.{k}")
        if dict(info["plan"], chunk_steps=0) != dict(plan._asdict(), chunk_steps=0):
            diff.append("steps/transient/blocks")
        if state is not None:
            diff.append("state (a run continued from a state cannot be matched to a checkpoint)")
        elif "start_key_data" not in arrays or not np.array_equal(arrays["start_key_data"],
                                                                   np.asarray(jax.random.key_data(keys))):
            diff.append("key")
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{where}: not a complete jaxcouette DSMC checkpoint ({type(e).__name__}: {e}); "
                         "the file was left untouched") from None
    if diff:
        raise ValueError(f"{where} is a checkpoint of another run ({', '.join(diff)} differ); it was left "
                         "untouched: pass another checkpoint path, or remove the file to start afresh")


def restore(path):
    """(metadata, settings, :class:`Progress`) of a restart file; the progress's ``plan`` is the
    schedule dict (the loop makes its ``Plan`` of it)."""
    meta, info, arrays = read_checkpoint(path)
    scene = Scene.from_dict(info["scene"])
    species = tuple(SpeciesState(*(jnp.asarray(arrays[f"s{s}_{f}"]) for f in SpeciesState._fields))
                    for s in range(len(scene.species)))
    state = State(key=jax.random.wrap_key_data(jnp.asarray(arrays["key_data"], jnp.uint32)),
                  step=jnp.asarray(arrays["step"]), species=species)
    n_acc = len(accumulators(scene))
    acc = tuple(jnp.asarray(arrays[f"acc{j}"]) for j in range(n_acc))
    blocks_done = [tuple(arrays[f"blocks{j}"][b] for j in range(n_acc)) for b in range(info["blocks_done"])]
    run = Progress(scene, _params(arrays), dict(info["plan"]), state, acc, blocks_done, info["position"],
                   tuple(info["budgets"]), start_key=arrays.get("start_key_data"))
    return meta, info, run


class Checkpoint(NamedTuple):
    """A restart file's content (see :func:`load_checkpoint`)."""

    scene: Scene
    params: Params
    position: int
    steps: int
    metadata: dict


def load_checkpoint(path) -> Checkpoint:
    """Scene, params, position and metadata of a restart file (without resuming)."""
    meta, info, arrays = read_checkpoint(path)
    return Checkpoint(Scene.from_dict(info["scene"]), _params(arrays), info["position"], info["plan"]["steps"], meta)
