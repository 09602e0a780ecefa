r"""The result of a DSMC run: :class:`SimulationResult` (immutable), its file (``save`` /
:func:`load_result`).

A result holds the per-block raw moment sums of every species (the data :func:`~.measure.measure`
reduces), the opt-in histogram counts and HCS observables, the schedule that was run, the final
state, the member keys and the settings (:func:`jaxcouette.metadata.run_metadata`). Format
``jaxcouette.dsmc.result/2`` (the per-wall params); files of format ``/1`` load with the symmetric
walls of their ``wall_speed``/``wall_temperature``.
"""
from __future__ import annotations

import dataclasses
import json
from typing import Optional

import jax
import numpy as np

from ..metadata import run_metadata
from .checkpoint import atomic_savez
from .params import Params
from .scene import Scene
from .step import State

__all__ = ["SimulationResult", "load_result", "RESULT_FORMAT"]

RESULT_FORMAT = "jaxcouette.dsmc.result/2"
_READABLE = ("jaxcouette.dsmc.result/1", RESULT_FORMAT)


@dataclasses.dataclass(frozen=True)
class SimulationResult:
    """Output of :func:`~jaxcouette.dsmc.simulate` (immutable: derive others with
    ``dataclasses.replace`` or :meth:`member`).

    Attributes:
        scene: the :class:`~.scene.Scene`; params: the :class:`~.params.Params` (numpy).
        columns: names of the raw moment columns (``scene.sample_columns``).
        sums: species name -> array ``ensemble_shape + (blocks, cells, columns)`` of per-block raw
            moment sums (each sampled step contributes the average of its pre- and post-collision
            sums).
        samples_per_block, steps, transient: the schedule actually run.
        wall_time: seconds of the run (compilation included); compile_time: seconds compiling.
        state: final :class:`~.step.State` (ensemble axis as params; None after :func:`load_result`).
        key_data: raw uint32 data of the member keys.
        budgets: final event-table sizes; devices: number of devices used.
        metadata: :func:`jaxcouette.metadata.run_metadata` of the run (settings, versions, machine).
        histograms: species -> ``ensemble_shape + (blocks, width)`` velocity-histogram counts (None
            unless the scene samples them, :mod:`~jaxcouette.dsmc.histograms`).
        hcs: ``ensemble_shape + (blocks, k)`` per-block sums of the HCS observables
            (:func:`~.step.hcs_columns`; None unless ``scene.hcs``; reduced by
            :func:`~jaxcouette.dsmc.hcs.measure_hcs`).
    """

    scene: Scene
    params: Params
    columns: tuple
    sums: dict
    samples_per_block: int
    steps: int
    transient: int
    wall_time: float
    compile_time: float = 0.0
    state: Optional[State] = None
    key_data: Optional[np.ndarray] = None
    budgets: tuple = ()
    devices: int = 1
    metadata: dict = dataclasses.field(default_factory=dict)
    histograms: Optional[dict] = None
    hcs: Optional[np.ndarray] = None

    @property
    def ensemble_shape(self) -> tuple:
        return self.params.ensemble_shape

    @property
    def blocks(self) -> int:
        return next(iter(self.sums.values())).shape[-3]

    @property
    def systems(self) -> tuple:
        """The :class:`~jaxcouette.system.System` of every member (1-tuple for a single run)."""
        from .params import systems_of

        return systems_of(self.scene, self.params)

    @property
    def system(self):
        """The physical system simulated (ValueError naming what differs when ensemble members
        simulate different systems: then see :attr:`systems`)."""
        from .params import common_system

        return common_system(self.systems)

    @property
    def particle_updates(self) -> int:
        """Particle-steps of all species and members."""
        return self.scene.total_particles * self.steps * self.params.ensemble_size

    def member(self, i, *, state=True) -> "SimulationResult":
        """Member ``i`` of an ensemble result, as a single-run result (``state=False``: without the
        particle state, which only a continuation needs)."""
        if not self.ensemble_shape:
            raise ValueError("member() needs an ensemble result")
        st = None if self.state is None or not state else jax.tree_util.tree_map(lambda x: x[i], self.state)
        return dataclasses.replace(
            self, params=self.params.member(i), sums={k: v[i] for k, v in self.sums.items()},
            histograms=None if self.histograms is None else {k: v[i] for k, v in self.histograms.items()},
            hcs=None if self.hcs is None else self.hcs[i],
            state=st, key_data=None if self.key_data is None else self.key_data[i])

    def members(self, *, state=True):
        """The single-run results of the members (or ``[self]`` for a single run)."""
        if not self.ensemble_shape:
            return [self]
        return [self.member(i, state=state) for i in range(self.ensemble_shape[0])]

    def settings(self) -> dict:
        return dict(scene=self.scene.to_dict(strict=False), params=self.params.to_dict(),
                    steps=self.steps, transient=self.transient, blocks=self.blocks,
                    samples_per_block=self.samples_per_block, columns=list(self.columns),
                    budgets=list(self.budgets), devices=self.devices,
                    wall_time=self.wall_time, compile_time=self.compile_time,
                    key_data=None if self.key_data is None else np.asarray(self.key_data).tolist())

    def save(self, path) -> None:
        """Save the block sums with the settings and :func:`~jaxcouette.metadata.run_metadata`
        (JSON inside the ``.npz``). The scene is saved losslessly (ValueError for a CustomModel whose
        functions cannot be imported)."""
        self.scene.to_dict()  # lossless or refuse, before anything is written
        meta = dict(self.metadata or run_metadata(**self.settings()), format=RESULT_FORMAT)
        meta["settings"] = self.settings()
        arrays = {f"sums_{k}": np.asarray(v) for k, v in self.sums.items()}
        arrays.update({f"hist_{k}": np.asarray(v) for k, v in (self.histograms or {}).items()})
        if self.hcs is not None:
            arrays["hcs"] = np.asarray(self.hcs)
        atomic_savez(path, metadata=np.array(json.dumps(meta)), **arrays)


def load_result(path) -> SimulationResult:
    """Load a result saved with :meth:`SimulationResult.save` (the particle state is not kept)."""
    with np.load(path, allow_pickle=False) as f:
        meta = json.loads(str(f["metadata"]))
        sums = {k[5:]: np.array(f[k]) for k in f.files if k.startswith("sums_")}
        hist = {k[5:]: np.array(f[k]) for k in f.files if k.startswith("hist_")} or None
        hcs = np.array(f["hcs"]) if "hcs" in f.files else None
    if meta.get("format") not in _READABLE:
        raise ValueError(f"{path}: not a jaxcouette DSMC result (format {meta.get('format')!r})")
    s = meta["settings"]
    return SimulationResult(
        scene=Scene.from_dict(s["scene"]), params=Params.from_dict(s["params"]),
        columns=tuple(s["columns"]), sums=sums, samples_per_block=s["samples_per_block"],
        steps=s["steps"], transient=s["transient"], wall_time=s["wall_time"],
        compile_time=s.get("compile_time", 0.0),
        key_data=None if s["key_data"] is None else np.asarray(s["key_data"], np.uint32),
        budgets=tuple(s["budgets"]), devices=s.get("devices", 1), metadata=meta, histograms=hist, hcs=hcs)
