"""Measured data of a fit: :class:`FitData`, its adapters (DSMC measurements) and the checks
and arrays the likelihood reads (module docstring of :mod:`jaxcouette.fit`)."""
from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from typing import Any

import jax
import numpy as np

from .._validate import check_real, choice, show

__all__ = ["FitData", "PARAMS", "OBSERVABLES", "MEASUREMENT_FIELDS"]

#: parameters that can be fitted (or fixed)
PARAMS = ("alpha", "alpha12", "mass_ratio", "size_ratio", "z")
#: observables, in the column order of residuals and pulls
OBSERVABLES = ("gamma", "chi")

#: Names read from DSMC measurements by :meth:`FitData.from_measurements` (attribute or key; then
#: the same name inside a ``settings`` attribute/key). Adapting to other field names is a change
#: of the right-hand side here. ``covariance`` is an optional (..., 3, 3) matrix over (a, γ, χ),
#: used for the pairs whose own fields are absent.
MEASUREMENT_FIELDS = {
    "a": "a", "a_err": "a_err",
    "gamma": "gamma", "gamma_err": "gamma_err",
    "chi": "chi", "chi_err": "chi_err",
    "cov_a_gamma": "cov_a_gamma", "cov_a_chi": "cov_a_chi", "cov_gamma_chi": "cov_gamma_chi",
    "covariance": "covariance",
    "mass_ratio": "mass_ratio", "size_ratio": "size_ratio",
    # run settings compared across a list of measurements (must agree to be fitted together)
    "alpha": "alpha", "alpha12": "alpha12", "model": "model",
}

_VALUE_FIELDS = ("a", "a_err", "gamma", "gamma_err", "chi", "chi_err", "cov_a_gamma", "cov_a_chi", "cov_gamma_chi")


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=["a", "gamma", "gamma_err", "chi", "chi_err", "mass_ratio", "size_ratio", "a_err",
                 "cov_a_gamma", "cov_a_chi", "cov_gamma_chi"],
    meta_fields=["notes", "system"],
)
@dataclasses.dataclass(frozen=True)
class FitData:
    """Measured Couette bulk data (a pytree; ``None`` entries are absent).

    Attributes:
        a: measured reduced shear rates :math:`a_i` (shape (n,)); γ and χ are measured at the same a.
        gamma, gamma_err: gas curvature γ_i and its standard error.
        chi, chi_err: impurity temperature ratio χ_i = T1/T2 and its standard error.
        mass_ratio: impurity μ = m1/m2 (scalar; needed with χ data unless fitted).
        size_ratio: impurity ω = d1/d2 (scalar; default 1 unless fitted).
        a_err: standard error of a_i (None: a is exact).
        cov_a_gamma, cov_a_chi, cov_gamma_chi: covariances of the errors at each point
            (None: 0, said in the fit's notes when the other errors are given).
        notes: provenance remarks carried into :attr:`FitResult.notes` (e.g. from
            :meth:`from_measurements`: which covariances were missing).
        system: the :class:`~jaxcouette.system.System` the data were measured on (None: not
            known): the gas (α or z, the collision-frequency model) and, with χ data, the one tracer
            species (μ, ω, α12). :func:`~jaxcouette.fit.fit_restitution` takes from it the model and
            every value it does not fit, and refuses a keyword that contradicts it.
            :meth:`from_measurements` sets it from DSMC measurements.

    Without any ``*_err`` the fit uses unit weights and scales the covariance by χ²/(n−p).
    For :func:`fit_restitution_batch`, every leaf carries a leading batch axis.
    """

    a: Any
    gamma: Any = None
    gamma_err: Any = None
    chi: Any = None
    chi_err: Any = None
    mass_ratio: Any = None
    size_ratio: Any = None
    a_err: Any = None
    cov_a_gamma: Any = None
    cov_a_chi: Any = None
    cov_gamma_chi: Any = None
    notes: tuple = ()
    system: Any = None

    def __post_init__(self):
        from ..system import System

        if self.system is not None and not isinstance(self.system, System):
            raise ValueError(f"system must be a jaxcouette.System or None, got {type(self.system).__name__}")

    @classmethod
    def from_measurements(cls, results, *, tracer=None, observables=None, mass_ratio=None, size_ratio=None,
                          system=None):
        """FitData from DSMC measurements: the one route from a simulation to a fit.

        Args:
            results: one measurement or a list of them: ``dsmc.Measurement`` objects (Couette
                runs, ensembles flattened), or their ``rows()`` dicts / any mapping or object with
                the fields of :data:`MEASUREMENT_FIELDS` (e.g. read back from JSON). Gas fields
                may carry a leading ensemble axis E; impurity fields a trailing tracer axis K.
            tracer: which tracer species when a run has several: an ``int`` index or a ``float``
                mass ratio.
            observables: subset of ``("gamma", "chi")`` to keep (default: every one present).
            mass_ratio, size_ratio: the impurity's μ, ω when the rows do not carry them; for
                ``Measurement`` objects only checked against the runs'.
            system: the :class:`~jaxcouette.system.System` of rows that do not carry one (for
                ``Measurement`` objects only checked against theirs).

        Returns:
            :class:`FitData` with a, a_err, the values, their errors and the a–γ, a–χ, γ–χ
            covariances; a missing covariance is taken as 0 and said in ``notes``. From
            ``Measurement`` objects its ``system`` is theirs (the chosen tracer alone, or the gas
            alone for γ data): the fit then needs no keyword the runs already fixed.

        Raises:
            ValueError: runs of different systems (naming what differs: alpha, model, the chosen
                tracer's μ, ω, α12), a Lees–Edwards run, an ambiguous or unknown tracer, no γ/χ
                values, a keyword that contradicts the runs.
        """
        items = list(results) if isinstance(results, (list, tuple)) else [results]
        if not items:
            raise ValueError("results is empty: pass one DSMC measurement or a list of them")
        from ..dsmc.measure import Measurement

        if all(isinstance(r, Measurement) for r in items):
            d = _from_runs(cls, items, tracer, observables)
            for name, given in (("mass_ratio", mass_ratio), ("size_ratio", size_ratio)):
                found = getattr(d, name)
                if given is not None and found is not None and not _same(given, found):
                    raise ValueError(f"{name}={show(given)} but the measurements were run with {name} = {show(found)}")
            if system is not None:
                diff = d.system.differences(system)
                if diff:
                    raise ValueError(f"system= contradicts the measurements' system ({'; '.join(diff)}; "
                                     "the runs' value first)")
            return d
        if any(isinstance(r, Measurement) for r in items):
            raise ValueError("results mixes dsmc.Measurement objects and other rows: pass one kind")
        keep = OBSERVABLES if observables is None else tuple(observables)
        for o in keep:
            choice("observables", o, OBSERVABLES)
        cols = {k: [] for k in _VALUE_FIELDS}
        settings = {}
        notes = []
        for idx, res in enumerate(items):
            part, st, nt = _read_measurement(res, idx, tracer, keep, mass_ratio, size_ratio)
            for k, v in st.items():
                if v is None:
                    continue
                if k in settings and not _same(settings[k], v):
                    raise ValueError(f"results[{idx}] has {k} = {show(v)} but results[0] has {show(settings[k])}: "
                                     "fit runs with the same settings together")
                settings.setdefault(k, v)
            for k in _VALUE_FIELDS:
                cols[k].append(part.get(k))
            notes += [n for n in nt if n not in notes]
        out = {}
        for k, parts in cols.items():
            present = [p is not None for p in parts]
            if any(present) and not all(present):
                if k.startswith("cov_"):
                    parts = [np.zeros_like(cols["a"][i]) if p is None else p for i, p in enumerate(parts)]
                    note = f"{k} missing in some measurements: taken as 0 there"
                    notes += [note] if note not in notes else []
                else:
                    raise ValueError(f"{k} is present in some measurements and missing in others")
            out[k] = np.concatenate(parts) if all(p is not None for p in parts) else None
        if out["gamma"] is None and out["chi"] is None:
            raise ValueError("the measurements have no gamma or chi values "
                             f"(looked for {MEASUREMENT_FIELDS['gamma']!r}, {MEASUREMENT_FIELDS['chi']!r})")
        mr = settings.get("mass_ratio") if out["chi"] is not None else None
        sr = settings.get("size_ratio") if out["chi"] is not None else None
        return cls(mass_ratio=None if mr is None else float(mr), size_ratio=None if sr is None else float(sr),
                   notes=tuple(notes), system=system, **out)


def _from_runs(cls, items, tracer, observables):
    """:class:`FitData` of real ``dsmc.Measurement`` objects (:meth:`FitData.from_measurements`)."""
    for i, m in enumerate(items):
        if m.scene is None:
            raise ValueError(f"results[{i}] is a Measurement without its scene")
        if m.scene.lees_edwards:
            raise ValueError(f"results[{i}] is a Lees–Edwards (USF) run: only Couette runs have a γ(a) to fit")
    has_tracer = all(m.scene.n_impurities for m in items)
    keep = (("gamma", "chi") if has_tracer else ("gamma",)) if observables is None else tuple(observables)
    for o in keep:
        choice("observables", o, OBSERVABLES)
    if not keep:
        raise ValueError("observables: nothing to fit (give 'gamma' and/or 'chi')")
    if "chi" in keep and not has_tracer:
        raise ValueError("observables: 'chi' needs tracer species in every measurement")
    systems, cols = [], {k: [] for k in _VALUE_FIELDS}
    flat = lambda v: np.asarray(v, dtype=float).reshape(-1)  # noqa: E731
    for i, m in enumerate(items):
        sysm = m.systems
        where = lambda e: f"results[{i}]" + (f" member {e}" if m.ensemble_shape else "")  # noqa: E731
        if "chi" in keep:
            T = sysm[0].n_tracers
            if tracer is None and T > 1:
                raise ValueError(f"results[{i}] has {T} tracer species (mass ratios "
                                 f"{[t.mass_ratio for t in sysm[0].tracers]}): pass tracer=<index or mass ratio>")
            j = sysm[0].tracer_index(0 if tracer is None else tracer)
            systems += [(where(e), s.select(j)) for e, s in enumerate(sysm)]
        else:
            j = None
            systems += [(where(e), s.gas()) for e, s in enumerate(sysm)]
        species = (lambda v: np.asarray(v)[..., j]) if not m.scene.scalar_tracer else (lambda v: np.asarray(v))  # noqa: E731
        cols["a"].append(flat(m.a))
        cols["a_err"].append(flat(m.a_err))
        if "gamma" in keep:
            for k in ("gamma", "gamma_err", "cov_a_gamma"):
                cols[k].append(flat(getattr(m, k)))
        if "chi" in keep:
            for k in ("chi", "chi_err", "cov_a_chi"):
                cols[k].append(flat(species(getattr(m, k))))
            if "gamma" in keep:
                cols["cov_gamma_chi"].append(flat(species(m.cov_gamma_chi)))
    name0, s0 = systems[0]
    for name, s in systems[1:]:
        diff = s.differences(s0)  # values: (this one vs the first)
        if diff:
            raise ValueError(f"{name} is another physical system than {name0} ({'; '.join(diff)}): "
                             "fit measurements of one system together")
    out = {k: (np.concatenate(v) if v else None) for k, v in cols.items()}
    t = s0.tracers[0] if "chi" in keep else None
    return cls(mass_ratio=None if t is None else t.mass_ratio, size_ratio=None if t is None else t.size_ratio,
               system=s0, **out)


def _same(x, y):
    if isinstance(x, str) or isinstance(y, str):
        return x == y
    try:
        return bool(np.allclose(np.asarray(x, float), np.asarray(y, float), rtol=1e-12, atol=0))
    except (TypeError, ValueError):
        return x == y


def _field(res, key):
    """Attribute or key ``MEASUREMENT_FIELDS[key]`` of a measurement, then inside its ``settings``."""
    name = MEASUREMENT_FIELDS[key]
    for obj in (res, _plain(res, "settings")):
        if obj is None:
            continue
        v = _plain(obj, name)
        if v is not None:
            return v
    return None


def _plain(obj, name):
    if isinstance(obj, Mapping):
        return obj.get(name)
    v = getattr(obj, name, None)
    return None if callable(v) else v  # a method of that name (Measurement.covariance) is no field


def _read_measurement(res, idx, tracer, keep, mass_ratio, size_ratio):
    """(values dict, settings dict, notes) of one measurement, E flattened, tracer selected."""
    where = f"results[{idx}]"
    a = _field(res, "a")
    if a is None:
        raise ValueError(f"{where} has no shear rate {MEASUREMENT_FIELDS['a']!r}")
    a = np.asarray(a, dtype=float)
    gas_nd = a.ndim
    raw = {k: _field(res, k) for k in _VALUE_FIELDS}
    for o in OBSERVABLES:
        if o not in keep:
            raw[o] = raw[o + "_err"] = None
    if "gamma" not in keep:
        raw["cov_a_gamma"] = raw["cov_gamma_chi"] = None
    if "chi" not in keep:
        raw["cov_a_chi"] = raw["cov_gamma_chi"] = None
    mat = _field(res, "covariance")
    if mat is not None:  # (..., 3, 3) over (a, gamma, chi) (or (..., 2, 2) over (a, gamma))
        mat = np.asarray(mat, dtype=float)
        pairs = {"cov_a_gamma": (0, 1, ("gamma",)), "cov_a_chi": (0, 2, ("chi",)),
                 "cov_gamma_chi": (1, 2, ("gamma", "chi"))}
        for k, (i, j, need) in pairs.items():
            if raw[k] is None and mat.shape[-1] > j and all(raw[o] is not None for o in need):
                raw[k] = mat[..., i, j]
    mr_set = _field(res, "mass_ratio")
    sr_set = _field(res, "size_ratio")
    has_chi = raw["chi"] is not None
    k_index = None
    if has_chi:
        chi = np.asarray(raw["chi"], dtype=float)
        if chi.ndim == gas_nd + 1:  # trailing tracer axis K
            K = chi.shape[-1]
            mrs = None if mr_set is None else np.broadcast_to(np.asarray(mr_set, float), (K,))
            if tracer is None:
                if K != 1:
                    raise ValueError(f"{where} has {K} tracers (mass ratios {show(mrs) if mrs is None else mrs.tolist()}):"
                                     " pass tracer=<index> or tracer=<mass ratio>")
                k_index = 0
            elif isinstance(tracer, (int, np.integer)) and not isinstance(tracer, bool):
                if not -K <= int(tracer) < K:
                    raise ValueError(f"tracer index {tracer} out of range for {K} tracers in {where}")
                k_index = int(tracer) % K
            else:
                t = check_real("tracer", tracer)
                if mrs is None:
                    raise ValueError(f"tracer={show(t)} selects by mass ratio but {where} has no "
                                     f"{MEASUREMENT_FIELDS['mass_ratio']!r}; pass an index")
                hit = np.flatnonzero(np.isclose(mrs, float(t), rtol=1e-9, atol=0))
                if hit.size != 1:
                    raise ValueError(f"tracer={show(t)}: {where} has mass ratios {mrs.tolist()}")
                k_index = int(hit[0])
        elif chi.ndim != gas_nd:
            raise ValueError(f"{where}: chi has shape {chi.shape}, expected {a.shape} or {a.shape} + (K,)")
        elif isinstance(tracer, (int, np.integer)) and not isinstance(tracer, bool) and tracer not in (0, -1):
            raise ValueError(f"tracer={tracer}: {where} has a single tracer (no K axis)")

    def pick(k, v):
        if v is None:
            return None
        v = np.asarray(v, dtype=float)
        if k_index is not None and v.ndim == gas_nd + 1:  # tracer axis (impurity fields, a covariance matrix)
            v = v[..., k_index]
        if v.shape != a.shape and v.ndim != 0:
            raise ValueError(f"{where}: {MEASUREMENT_FIELDS.get(k, k)} has shape {v.shape}, expected {a.shape}"
                             + (" (+ a tracer axis)" if has_chi else ""))
        return np.broadcast_to(v, a.shape).reshape(-1).copy()

    vals = {k: pick(k, raw[k]) for k in _VALUE_FIELDS}
    vals["a"] = a.reshape(-1).copy()
    st = {"alpha": _field(res, "alpha"), "alpha12": _field(res, "alpha12"), "model": _field(res, "model")}
    if vals["chi"] is not None:
        sel = lambda v: None if v is None else (np.asarray(v, float)[k_index] if (k_index is not None and np.ndim(v) == 1)  # noqa: E731
                                                  else float(np.asarray(v, float).reshape(-1)[0]))
        mr, sr = sel(mr_set), sel(sr_set)
        for name, given, found in (("mass_ratio", mass_ratio, mr), ("size_ratio", size_ratio, sr)):
            if given is not None and found is not None and not _same(given, found):
                raise ValueError(f"{name}={show(given)} but {where} was run with {name} = {show(found)}")
        st["mass_ratio"] = mass_ratio if mass_ratio is not None else mr
        st["size_ratio"] = size_ratio if size_ratio is not None else sr
    st = {k: (v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v) for k, v in st.items()}
    notes = []
    errs = vals["a_err"] is not None
    for k, need in (("cov_a_gamma", errs and vals["gamma"] is not None), ("cov_a_chi", errs and vals["chi"] is not None),
                    ("cov_gamma_chi", vals["gamma"] is not None and vals["chi"] is not None)):
        if need and vals[k] is None:
            vals[k] = np.zeros_like(vals["a"])
            notes.append(f"no {k} in the measurements: taken as 0")
    return vals, st, notes



# ----------------------------------------------------------------------------- preparation
def as_data(data):
    if isinstance(data, FitData):
        return data
    if isinstance(data, Mapping):
        names = {f.name for f in dataclasses.fields(FitData)}
        bad = set(data) - names
        if bad:
            raise ValueError(f"unknown data fields {sorted(bad)}; FitData has {sorted(names)}")
        return FitData(**dict(data))
    raise TypeError(f"data must be a FitData or a dict, got {type(data).__name__}")


def stack_data(ds):
    ds = [as_data(x) for x in ds]
    if not ds:
        raise ValueError("data is an empty list")
    out = {}
    for f in dataclasses.fields(FitData):
        vals = [getattr(d, f.name) for d in ds]
        if f.name == "notes":
            out[f.name] = tuple(dict.fromkeys(n for v in vals for n in v))
            continue
        if f.name == "system":
            known = [(i, v) for i, v in enumerate(vals) if v is not None]
            for i, v in known[1:]:
                diff = v.differences(known[0][1])
                if diff:
                    raise ValueError(f"data[{i}].system differs from data[{known[0][0]}].system ({'; '.join(diff)}): "
                                     "a batch is one physical system")
            if known and len(known) != len(vals):
                raise ValueError("data.system is given for some datasets of the batch and not for others")
            out[f.name] = known[0][1] if known else None
            continue
        present = [v is not None for v in vals]
        if any(present) and not all(present):
            raise ValueError(f"data.{f.name} is given for some datasets of the batch and not for others")
        if all(present):
            shapes = {np.shape(v) for v in vals}
            if len(shapes) != 1:
                raise ValueError(f"data.{f.name} has different shapes across the batch: {sorted(shapes)}")
            out[f.name] = np.stack([np.asarray(v, dtype=float) for v in vals])
        else:
            out[f.name] = None
    return FitData(**out)


def _numeric(name, v):
    check_real(name, v)
    return np.asarray(v, dtype=float)


def check_data(data, batched):
    """Concrete checks of the data; returns a dict of float64 arrays with a leading batch axis."""
    d = {f.name: getattr(data, f.name) for f in dataclasses.fields(FitData) if f.name not in ("notes", "system")}
    if d["a"] is None:
        raise ValueError("data.a (the measured shear rates) is required")
    if d["gamma"] is None and d["chi"] is None:
        raise ValueError("data needs gamma and/or chi values (data.gamma, data.chi)")
    for obs in OBSERVABLES:
        if d[obs] is None and d[obs + "_err"] is not None:
            raise ValueError(f"data.{obs}_err is given without data.{obs}")
    d = {k: (None if v is None else _numeric(f"data.{k}", v)) for k, v in d.items()}
    a = d["a"]
    want = 2 if batched else 1
    if a.ndim != want:
        raise ValueError(f"data.a must be {'(batch, n)' if batched else '1-D (n,)'}, got shape {a.shape}")
    if a.shape[-1] == 0:
        raise ValueError("data.a is empty: at least one data point is needed")
    for k in _VALUE_FIELDS[1:]:
        v = d[k]
        if v is not None and v.shape != a.shape:
            n_v = v.shape[-1] if v.ndim else 1
            raise ValueError(f"data.{k} has {'shape ' + str(v.shape) if batched else str(n_v) + ' values'} but data.a has "
                             f"{'shape ' + str(a.shape) if batched else str(a.shape[-1])}: give one value per shear rate")
    for k, v in d.items():
        if v is not None:
            check_real(f"data.{k}", v)  # finite
    check_real("data.a", a, 0.0, None)
    for k in ("a_err", "gamma_err", "chi_err"):
        if d[k] is not None:
            check_real(f"data.{k}", d[k], 0.0, None, lo_open=True)
    for k in ("mass_ratio", "size_ratio"):
        v = d[k]
        if v is not None:
            if v.ndim > (1 if batched else 0) or (batched and v.ndim == 1 and v.shape[0] != a.shape[0]):
                raise ValueError(f"data.{k} must be a scalar{' or one per dataset' if batched else ''}, got shape {v.shape}")
            check_real(f"data.{k}", v, 0.0, None, lo_open=True)
    has_y_err = [d[o + "_err"] is not None for o in OBSERVABLES if d[o] is not None]
    if any(has_y_err) and not all(has_y_err):
        raise ValueError("give the errors of every observable (data.gamma_err and data.chi_err) or of none")
    if d["a_err"] is not None and not all(has_y_err):
        raise ValueError("data.a_err needs the errors of the values too (data.gamma_err / data.chi_err): "
                         "an error in a cannot be weighed against unit weights")
    for k, need in (("cov_a_gamma", ("a_err", "gamma_err")), ("cov_a_chi", ("a_err", "chi_err")),
                    ("cov_gamma_chi", ("gamma_err", "chi_err"))):
        if d[k] is not None and any(d[n] is None for n in need):
            raise ValueError(f"data.{k} needs data.{need[0]} and data.{need[1]}")
    if not batched:
        d = {k: (None if v is None else v[None]) for k, v in d.items()}
    B = d["a"].shape[0]
    for k in ("mass_ratio", "size_ratio"):
        if d[k] is not None:
            d[k] = np.broadcast_to(d[k], (B,)).astype(float).copy()
    return d


def observation_arrays(d, kind, batched):
    """y (B,n,k), Cyy (B,n,k,k), cay (B,n,k), a_var (B,n), mask (B,n,k) and the notes."""
    a = d["a"]
    B, n = a.shape
    obs = ("gamma",) if kind == "gas" else OBSERVABLES
    k = len(obs)
    y = np.zeros((B, n, k))
    mask = np.zeros((B, n, k))
    sd = np.ones((B, n, k))
    cay = np.zeros((B, n, k))
    notes = []
    weighted = any(d[o + "_err"] is not None for o in obs if d[o] is not None)
    for j, o in enumerate(obs):
        if d[o] is None:
            continue
        y[..., j] = d[o]
        mask[..., j] = 1.0
        if d[o + "_err"] is not None:
            sd[..., j] = d[o + "_err"]
        cname = f"cov_a_{o}"
        if d[cname] is not None:
            cay[..., j] = d[cname]
        elif d["a_err"] is not None:
            notes.append(f"no {cname} given: taken as 0")
    Cyy = np.zeros((B, n, k, k))
    for j in range(k):
        Cyy[..., j, j] = sd[..., j] ** 2
    if k == 2 and d["gamma"] is not None and d["chi"] is not None:
        if d["cov_gamma_chi"] is not None:
            Cyy[..., 0, 1] = Cyy[..., 1, 0] = d["cov_gamma_chi"]
        elif weighted:
            notes.append("no cov_gamma_chi given: taken as 0")
    a_var = np.zeros((B, n)) if d["a_err"] is None else d["a_err"] ** 2
    # the joint covariance of (a, y) at every point must be positive definite (positive
    # semi-definite in a when a_err is absent)
    joint = np.zeros((B, n, k + 1, k + 1))
    joint[..., 0, 0] = a_var + (a_var == 0)
    joint[..., 0, 1:] = joint[..., 1:, 0] = cay
    joint[..., 1:, 1:] = np.where(mask[..., :, None] * mask[..., None, :] > 0, Cyy, np.eye(k))
    ev = np.linalg.eigvalsh(joint)
    bad = ev[..., 0] <= 1e-14 * ev[..., -1]
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        which = [c for c in ("cov_a_gamma", "cov_a_chi", "cov_gamma_chi") if d[c] is not None]
        raise ValueError(f"data.{'/'.join(which) or 'covariance'}: the covariance of (a, gamma, chi) at index "
                         f"{idx if batched else idx[-1]} is not positive definite "
                         "(each |cov(x, y)| must be below err_x * err_y)")
    return obs, y, Cyy, cay, a_var, mask, notes, weighted



def pad_points(arr, n_to, axis=1):
    n = arr.shape[axis]
    if n == n_to:
        return arr
    idx = np.concatenate([np.arange(n), np.full(n_to - n, n - 1)])
    return np.take(arr, idx, axis=axis)

