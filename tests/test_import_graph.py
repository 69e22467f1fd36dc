"""The package's import graph, read from the source with ``ast`` (nothing is imported): no
module imports itself through others, every import points down the layers of DESIGN.md or
sideways within one, and torch / Newton are imported only where the layers allow.

Every import statement counts, those inside functions included: a lazy import is still a
dependency, and a circle of lazy imports is still a circle."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"dexplore": ROOT / "dexplore", "dexplore_kernels": ROOT / "kernels", "dexplore_assets": ROOT / "assets"}

# Higher imports lower or equal, never higher. Most specific prefix wins.
LAYERS = {
    "dexplore_kernels": 0,  # pure Warp kernels
    "dexplore_assets": 0,  # data files (hand models, hulls, the bundled corpus) and their builders
    "dexplore": 0,  # the package's __init__ (its version)
    "dexplore.assets": 1,  # hands, objects
    "dexplore.data": 1,  # references, corpora
    "dexplore.sim": 2,  # the Newton world
    "dexplore.env": 3,  # the vectorized task
    "dexplore.learn": 4,  # PPO, checkpoints, run folders, the training config
    "dexplore.eval": 4,  # Table 1 metrics and evaluation rollouts
    "dexplore.baselines": 4,  # Table 1's baselines: retargeting (dex-retargeting) to robot references
    "dexplore.deploy": 4,  # exported policies, the control loop, the simulated robot
    "dexplore.viewer": 5,  # live viewer, rollout recording and export
    "dexplore.sweep": 6,  # experiment sweeps (start dexplore-train as a subprocess)
    "dexplore.cli": 7,  # the commands
}
# Third-party packages only some modules may import (DESIGN.md: only dexplore.sim talks to
# Newton; the kernels import neither torch nor Newton). A prefix allows its submodules.
RESTRICTED = {
    # the viewer draws the shapes of a built Newton model (viewer.geometry.shape_mesh)
    "newton": ("dexplore.sim", "dexplore.viewer"),
    "mujoco_warp": ("dexplore.sim",),
    "torch": ("dexplore.learn", "dexplore.eval", "dexplore.deploy", "dexplore.viewer", "dexplore.sweep", "dexplore.cli",
              # the env hands the learner zero-copy torch views of its arrays (obs, reward, done,
              # the scope counters), the world those of its read-outs
              "dexplore.env.task", "dexplore.env.scopes", "dexplore.sim.world",
              # MANO forward kinematics at ingest runs the smplx package, which is torch
              "dexplore.data.loaders.mano"),
}


def _module_name(pkg: str, root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join([pkg, *parts])


def _sources() -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is a package __init__)."""
    out = {}
    for pkg, root in PACKAGES.items():
        for path in sorted(root.rglob("*.py")):
            out[_module_name(pkg, root, path)] = (path, path.name == "__init__.py")
    return out


def _imports(name: str, path: Path, is_pkg: bool, known: set[str]) -> list[tuple[str, int]]:
    """(imported module or third-party top-level name, line) for every import in the file."""
    tree = ast.parse(path.read_text(), str(path))
    here = name if is_pkg else name.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            for a in node.names:  # `from pkg import submodule` imports the submodule
                sub = f"{mod}.{a.name}"
                found.append((sub if sub in known else mod, node.lineno))
    return found


def _resolve(target: str, known: set[str]) -> str:
    """The module of ours that ``target`` names (the longest known prefix), or its top-level
    third-party package."""
    parts = target.split(".")
    for i in range(len(parts), 0, -1):
        if ".".join(parts[:i]) in known:
            return ".".join(parts[:i])
    return parts[0]


def _layer_key(module: str) -> str | None:
    parts = module.split(".")
    for i in range(len(parts), 0, -1):
        if ".".join(parts[:i]) in LAYERS:
            return ".".join(parts[:i])
    return None


def import_graph() -> tuple[dict[str, dict[str, int]], dict[str, dict[str, int]], dict[str, Path]]:
    """(edges between our modules, imports of third-party packages, files): each as
    {module: {imported: first line}}."""
    sources = _sources()
    known = set(sources)
    ours, external = {}, {}
    for name, (path, is_pkg) in sources.items():
        ours[name], external[name] = {}, {}
        for target, line in _imports(name, path, is_pkg, known):
            mod = _resolve(target, known)
            into = ours if mod in known else external
            if mod != name:
                into[name].setdefault(mod, line)
    return ours, external, {n: p for n, (p, _) in sources.items()}


GRAPH, EXTERNAL, FILES = import_graph()


def _where(module: str, line: int) -> str:
    return f"{FILES[module].relative_to(ROOT)}:{line}"


def test_the_graph_is_read_from_the_source():
    # the reader itself: a relative import, a package __init__ re-export and a lazy import are edges
    assert "dexplore.cli.train" in GRAPH and "dexplore_kernels.rewards" in GRAPH
    assert "dexplore.learn.checkpoint" in GRAPH["dexplore.learn"]  # `from dexplore.learn.checkpoint import`
    assert "dexplore.cli.errors" in GRAPH["dexplore.cli.train"]  # `from .errors import` inside main()
    assert "torch" in EXTERNAL["dexplore.learn.ppo"]
    assert all(_layer_key(m) is not None for m in GRAPH), [m for m in GRAPH if _layer_key(m) is None]


def _cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    cycles = _cycles(GRAPH)
    described = []
    for comp in cycles:
        edges = [f"{a} -> {b} ({_where(a, GRAPH[a][b])})" for a in comp for b in GRAPH[a] if b in comp]
        described.append("; ".join(edges))
    assert not cycles, "modules that import each other (directly or through others):\n" + "\n".join(described)


def _upward(graph: dict[str, dict[str, int]]) -> list[tuple[str, str, int]]:
    """Edges (importer, imported, line) from a lower layer's module to a higher one's."""
    return [(a, b, line) for a, targets in sorted(graph.items()) for b, line in sorted(targets.items())
            if LAYERS[_layer_key(b)] > LAYERS[_layer_key(a)]]


def test_imports_point_down_the_layers():
    upward = [f"{a} (layer {_layer_key(a)}) imports {b} (layer {_layer_key(b)}) at {_where(a, line)}"
              for a, b, line in _upward(GRAPH)]
    assert not upward, "imports pointing up the layers:\n" + "\n".join(upward)


@pytest.mark.parametrize("package", sorted(RESTRICTED))
def test_restricted_packages_only_where_allowed(package):
    allowed = RESTRICTED[package]
    bad = [f"{m} imports {package} at {_where(m, ext[package])}" for m, ext in sorted(EXTERNAL.items())
           if package in ext and not any(m == p or m.startswith(p + ".") for p in allowed)]
    assert not bad, f"{package} may be imported only by {', '.join(allowed)}:\n" + "\n".join(bad)


def test_the_checks_catch_a_violation():
    # the checks themselves, on a copy of the graph with one bad edge added each
    graph = {k: dict(v) for k, v in GRAPH.items()}
    graph["dexplore.sim.world"]["dexplore.env.task"] = 1  # env imports sim: a circle, and sim -> env points up
    assert any({"dexplore.sim.world", "dexplore.env.task"} <= set(c) for c in _cycles(graph))
    assert ("dexplore.sim.world", "dexplore.env.task", 1) in _upward(graph)
    assert _cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {}}) == []
    assert _cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}}) == [["a", "b", "c"]]
