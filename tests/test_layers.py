"""The package's layers point only down, and its modules import each other without cycles.

Every module's imports are read with ``ast`` (module level and inside functions, absolute and
relative, ``import x`` and ``from x import y``) and resolved to the modules of the package. Layers,
bottom to top (a module may import its own layer, without cycles, and the layers below it):

0. kernels and infrastructure: numerics and plumbing, plus ``plotting`` (a leaf: matplotlib helpers
   that import nothing of the package, so the fit's residual plot, the figures and the comparison
   all use it — checked below);
1. ``models``, ``system`` (the collision laws and the physical system as one value);
2. the theory (``jaxcouette/__init__``, the public face, sits here: it imports the theory eagerly and
   the layers above only on attribute access, through ``importlib``);
3. the simulators: ``dsmc/`` and ``kinetic/`` (kinetic may use dsmc's helpers; dsmc never imports kinetic);
4. ``fit/``;
5. figures and comparisons;
6. the command line.

A module that is in no layer fails the test (add it to :data:`LAYERS`).
"""
from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "jaxcouette"

#: bottom to top: (layer name, module names relative to the package; a sub-package counts whole)
LAYERS = (
    ("kernels", {"special", "quadrature", "roots", "_config", "_validate", "_batching", "cache", "programs",
                 "metadata", "result", "_version", "plotting"}),
    ("models", {"models", "system"}),
    ("theory", {"__init__", "trace", "ffunctions", "critical", "gas", "impurity", "distribution", "theory",
                "rates", "sweep", "diagnostics", "couette_classes"}),
    ("simulation", {"dsmc", "kinetic"}),
    ("fit", {"fit"}),
    ("figures", {"figures", "comparison", "distribution_figures"}),
    ("cli", {"cli", "__main__"}),
)
#: modules that may import nothing of the package at all (importable from every layer)
LEAVES = {"plotting"}
#: (importer unit, imported unit) pairs forbidden even within a layer
FORBIDDEN = {("dsmc", "kinetic"): "the DSMC does not depend on the kinetic solver (kinetic may use dsmc)"}
#: The known exceptions, one explicit list (empty: keep it so): (importing module, imported module) -> why.
#: The last ones (dsmc/measure.py building a FitData for Measurement.to_fit_data / dsmc.fit_data) went
#: when FitData.from_measurements in fit/data.py became the one Measurement -> FitData route.
ALLOWED_UPWARD: dict = {}


def _modules(package_dir):
    """{dotted module name: path} of every .py file of the package (``pkg.sub`` for ``sub/__init__.py``)."""
    base = package_dir.name
    out = {}
    for path in sorted(package_dir.rglob("*.py")):
        parts = list(path.relative_to(package_dir).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join([base] + parts)] = path
    return out


def _unit(name, base):
    """The layer unit of a dotted module name: its first component below the package (``__init__``
    for the package itself)."""
    parts = name.split(".")
    return "__init__" if len(parts) == 1 else parts[1]


def imports(package_dir):
    """[(importer, line, imported module)] of every import of a package module that names a module
    of the package (resolved to the deepest module: ``from . import errors`` is ``pkg.dsmc.errors``,
    ``from ..fit import FitData`` is ``pkg.fit``)."""
    mods = _modules(package_dir)
    base = package_dir.name
    out = []
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [al.name for al in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    parts = pkg.split(".")
                    if node.level - 1 >= len(parts):
                        continue
                    mod = ".".join(parts[:len(parts) - (node.level - 1)])
                    if node.module:
                        mod += "." + node.module
                else:
                    mod = node.module or ""
                for al in node.names:
                    sub = f"{mod}.{al.name}"
                    targets.append(sub if sub in mods else mod)
            for t in targets:
                if t != base and not t.startswith(base + "."):
                    continue
                while t not in mods and "." in t:  # `import pkg.a.b` of a name inside a module
                    t = t.rpartition(".")[0]
                if t in mods:
                    out.append((name, node.lineno, t))
    return out


def _layer_of():
    m = {}
    for i, (_, units) in enumerate(LAYERS):
        for u in units:
            m[u] = i
    return m


def violations(package_dir, allowed=ALLOWED_UPWARD):
    """Messages naming every upward or forbidden import (module, line, what it imports) and every
    import cycle (its modules and lines), and every module in no layer."""
    layer = _layer_of()
    base = package_dir.name
    mods = _modules(package_dir)
    msgs = []
    for name in mods:
        if _unit(name, base) not in layer:
            msgs.append(f"{name}: in no layer (add '{_unit(name, base)}' to tests/test_layers.py LAYERS)")
    edges = {}
    for src, line, dst in imports(package_dir):
        us, ud = _unit(src, base), _unit(dst, base)
        if us not in layer or ud not in layer or src == dst:
            continue
        rel = str(mods[src].relative_to(package_dir.parent))
        if (src, dst) in allowed:
            continue
        if us in LEAVES:
            msgs.append(f"{rel}:{line}: {src} is a leaf module but imports {dst}")
        if layer[ud] > layer[us]:
            msgs.append(f"{rel}:{line}: {src} (layer {LAYERS[layer[us]][0]}) imports {dst} "
                        f"(layer {LAYERS[layer[ud]][0]}, above it)")
        if (us, ud) in FORBIDDEN:
            msgs.append(f"{rel}:{line}: {src} imports {dst}: {FORBIDDEN[(us, ud)]}")
        edges.setdefault(src, {}).setdefault(dst, line)
    for comp, cyc in _cycles(edges):
        steps = " -> ".join(f"{a} (line {edges[a][b]})" for a, b in zip(cyc, cyc[1:] + cyc[:1]))
        msgs.append(f"import cycle: {steps} -> {cyc[0]}" + (
            f" (the cycles join {', '.join(sorted(comp))})" if len(comp) > len(cyc) else ""))
    return msgs


def _cycles(edges):
    """(component, one cycle through it) per strongly connected component of more than one module."""
    index, low, stack, on, comps, counter = {}, {}, [], set(), [], [0]

    def visit(v):  # Tarjan
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(set(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    out = []
    for comp in comps:  # the shortest cycle through the component's first module (breadth first)
        start = min(comp)
        prev, queue, end = {start: None}, [start], None
        while queue and end is None:
            v = queue.pop(0)
            for w in sorted(edges.get(v, {})):
                if w == start:
                    end = v
                    break
                if w in comp and w not in prev:
                    prev[w] = v
                    queue.append(w)
        path = [end]
        while prev[path[-1]] is not None:
            path.append(prev[path[-1]])
        out.append((comp, path[::-1]))
    return out


def test_layers_point_down_and_no_cycles():
    msgs = violations(PACKAGE)
    assert not msgs, "\n".join(msgs)


def test_known_exceptions_still_exist():
    """Every allowed exception is a real import (an entry whose import is gone must be deleted)."""
    found = {(src, dst) for src, _, dst in imports(PACKAGE)}
    stale = [k for k in ALLOWED_UPWARD if k not in found]
    assert not stale, f"delete these entries of ALLOWED_UPWARD, the imports are gone: {stale}"


def _package(tmp_path, files):
    pkg = tmp_path / "jaxcouette"
    for rel, text in files.items():
        p = pkg / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return pkg


def test_the_checker_finds_upward_imports_cycles_and_unknown_modules(tmp_path):
    pkg = _package(tmp_path, {
        "__init__.py": "from .gas import solve\n",
        "_config.py": "",
        "models.py": "def f():\n    from .gas import solve  # function level, upward\n",
        "gas.py": "from . import models\nfrom ._config import x\n\ndef solve():\n    import jaxcouette.impurity\n",
        "impurity.py": "from .gas import solve\n",
        "dsmc/__init__.py": "from .run import go\n",
        "dsmc/run.py": "from ..kinetic import k\nfrom ..fit import F\n",
        "kinetic/__init__.py": "",
        "fit/__init__.py": "",
        "plotting.py": "from .models import f\n",
        "stray.py": "",
    })
    msgs = violations(pkg, allowed={})
    text = "\n".join(msgs)
    assert "jaxcouette/models.py:2: jaxcouette.models (layer models) imports jaxcouette.gas (layer theory" in text
    assert "jaxcouette/dsmc/run.py:2: jaxcouette.dsmc.run (layer simulation) imports jaxcouette.fit" in text
    assert "jaxcouette/dsmc/run.py:1: jaxcouette.dsmc.run imports jaxcouette.kinetic: the DSMC does not" in text
    assert "jaxcouette/plotting.py:1: jaxcouette.plotting is a leaf module but imports jaxcouette.models" in text
    assert "jaxcouette.stray: in no layer" in text
    cycles = [m for m in msgs if m.startswith("import cycle")]
    # gas <-> impurity (a function-level import) and gas <-> models: one tangle, both named
    assert len(cycles) == 1 and "jaxcouette.gas (line 5) -> jaxcouette.impurity (line 1) -> jaxcouette.gas" in cycles[0]
    assert "join jaxcouette.gas, jaxcouette.impurity, jaxcouette.models" in cycles[0], cycles
    assert violations(pkg, allowed={("jaxcouette.dsmc.run", "jaxcouette.fit"): "known"}) != msgs


@pytest.mark.parametrize("src, line, dst", [
    ("jaxcouette.dsmc.measure", None, "jaxcouette.dsmc.errors"),  # from . import errors as _errors
    ("jaxcouette.fit.api", None, "jaxcouette.cache"),  # from .. import cache
    ("jaxcouette.cli", None, "jaxcouette.dsmc"),  # from . import dsmc (function level)
])
def test_imports_resolve_to_modules(src, line, dst):
    assert (src, dst) in {(s, d) for s, _, d in imports(PACKAGE)}
