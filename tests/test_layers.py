"""The layers hold: every module of the tree sits in one layer, imports only its own
layer and those it may, reaches (through any chain of our modules) none of the
packages its layer must not, and no import cycle exists.

Read from the sources with `ast`, nothing imported. Every import statement
counts, a lazy one inside a function included: it is still a dependency.
Relative imports are resolved, and `from pkg import name` depends on the
submodule pkg.name where there is one. What a module reaches also includes the
packages above every module it imports (Python runs their __init__ first);
cycles count only the imports written, since a package running before its
submodules is no cycle.
"""

from __future__ import annotations

import ast
import collections
import dataclasses
import fnmatch
import itertools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# (source root, top-level package): module names are paths below the source root
PACKAGES = (("workers", "stepstone"), ("backend", "stepstone_service"))
EXCLUDED = ("stepstone_service/migrations/versions/*",)
HTTP = ("fastapi", "starlette", "sse_starlette", "uvicorn")


@dataclasses.dataclass(frozen=True)
class Layer:
    name: str
    include: tuple[str, ...]  # fnmatch patterns on the path below the source root ("*" spans folders)
    may_import: tuple[str, ...] = ()  # layers besides its own
    must_not_reach: tuple[str, ...] = ()  # module names, ours or third-party, and their submodules
    exclude: tuple[str, ...] = ()
    must_not_import: tuple[str, ...] = ()  # ... in the file itself


# bottom to top
LAYERS = (
    Layer("shared", ("stepstone/__init__.py", "stepstone/errors.py")),
    # the exported controller's runner, a script `export` copies out verbatim to run where no
    # Stepstone is installed: the standard library, numpy and mujoco only (its package above it,
    # `stepstone`, is the shared layer's, which is why it "may import" shared; it imports nothing
    # of ours, and tests/test_export.py runs it with stepstone unimportable)
    Layer("standalone", ("stepstone/standalone/*",),
          may_import=("shared",),
          must_not_reach=("numba", "ray", "sqlalchemy", "alembic", *HTTP, "httpx", "cma", "stepstone_service"),
          must_not_import=("stepstone",)),
    Layer("simulation",
          ("stepstone/characters/*", "stepstone/tasks/*",
           *(f"stepstone/{m}.py" for m in ("gait", "simulation", "completion", "evaluation", "perturb", "course",
                                            "replay", "bench", "export", "render"))),
          may_import=("shared",),
          must_not_reach=("ray", "sqlalchemy", "alembic", *HTTP, "httpx", "stepstone_service", "stepstone.methods")),
    Layer("algorithms", ("stepstone/methods/*",),
          may_import=("shared",),
          must_not_reach=("mujoco", "numba", "ray", "sqlalchemy", "fastapi", "starlette", "httpx",
                          "stepstone_service")),
    Layer("runs",
          tuple(f"stepstone/{m}.py" for m in ("continuation", "runspec", "robust", "distributed", "cli", "__main__",
                                               "bench_ray", "client", "region")),
          may_import=("algorithms", "simulation", "shared"),
          must_not_reach=("sqlalchemy", "alembic", *HTTP, "stepstone_service")),
    Layer("service", ("stepstone_service/*",),
          exclude=("stepstone_service/api/*", "stepstone_service/cli.py", "stepstone_service/bench_api.py"),
          may_import=("runs", "algorithms", "simulation", "shared"),
          must_not_reach=HTTP),
    # ORM rows and the simulator stay behind the service
    Layer("web", ("stepstone_service/api/*",),
          may_import=("service", "runs", "algorithms", "simulation", "shared"),
          must_not_import=("mujoco", "numba", "ray", "sqlalchemy", "stepstone_service.models",
                           "stepstone.characters", "stepstone.simulation", "stepstone.evaluation")),
    Layer("commands", ("stepstone_service/cli.py", "stepstone_service/bench_api.py"),
          may_import=("web", "service", "runs", "algorithms", "simulation", "shared")),
)
BY_NAME = {layer.name: layer for layer in LAYERS}


def _under(name: str, prefixes) -> str | None:
    """The first of `prefixes` that is `name` or a package above it."""
    return next((p for p in prefixes if name == p or name.startswith(p + ".")), None)


@dataclasses.dataclass
class Module:
    name: str
    path: str  # below its source root, e.g. "stepstone/gait.py"
    shown: str  # relative to the repository, for messages
    package: bool
    raw: list[tuple[int, str, tuple[str, ...]]]  # (line, absolute module, names imported from it or ())


@dataclasses.dataclass
class Tree:
    modules: dict[str, Module]
    own: tuple[str, ...]
    edges: dict[str, dict[str, int]] = dataclasses.field(default_factory=dict)  # module -> our module -> line
    external: dict[str, dict[str, int]] = dataclasses.field(default_factory=dict)  # module -> third-party -> line
    unresolved: list[str] = dataclasses.field(default_factory=list)

    def layer_of(self, name: str) -> Layer | None:
        layers = layers_of(self.modules[name].path)
        return layers[0] if len(layers) == 1 else None

    def parent(self, name: str) -> str | None:
        """The package Python runs before the module."""
        head = name.rpartition(".")[0]
        while head and head not in self.modules:
            head = head.rpartition(".")[0]
        return head or None


def layers_of(path: str) -> list[Layer]:
    return [layer for layer in LAYERS
            if any(fnmatch.fnmatchcase(path, p) for p in layer.include)
            and not any(fnmatch.fnmatchcase(path, p) for p in layer.exclude)]


def _raw_imports(tree: ast.AST, name: str, package: bool) -> list[tuple[int, str, tuple[str, ...]]]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, ()) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = name.split(".") if package else name.split(".")[:-1]
                parts = parts[: len(parts) - (node.level - 1)]
                base = ".".join(parts + ([node.module] if node.module else []))
            out.append((node.lineno, base, tuple(a.name for a in node.names)))
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and (isinstance(node.func, ast.Name) and node.func.id == "__import__"
                   or isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")):
            out.append((node.lineno, node.args[0].value, ()))  # __import__("x"), importlib.import_module("x")
    return out


def scan(root: Path, packages=PACKAGES, excluded=EXCLUDED) -> Tree:
    modules = {}
    for src, top in packages:
        for file in sorted((root / src / top).rglob("*.py")):
            path = file.relative_to(root / src).as_posix()
            if any(fnmatch.fnmatchcase(path, p) for p in excluded):
                continue
            package = file.name == "__init__.py"
            parts = path[: -len(".py")].split("/")
            name = ".".join(parts[:-1] if package else parts)
            modules[name] = Module(name, path, file.relative_to(root).as_posix(), package,
                                   _raw_imports(ast.parse(file.read_text(), str(file)), name, package))
    tree = Tree(modules, tuple(top for _, top in packages))
    for m in modules.values():
        edges, external = tree.edges.setdefault(m.name, {}), tree.external.setdefault(m.name, {})
        for line, target, names in m.raw:
            if not _under(target, tree.own):
                external.setdefault(target, line)
                continue
            found = [f"{target}.{n}" for n in names if f"{target}.{n}" in modules]  # from pkg import submodule
            if len(found) < len(names) or not names:  # a name defined in the module itself
                head = target
                while head and head not in modules:
                    head = head.rpartition(".")[0]
                if head:
                    found.append(head)
                else:
                    tree.unresolved.append(f"{m.shown}:{line}: {target}")
            for t in found:
                if t != m.name:
                    edges.setdefault(t, line)
    return tree


def _chain_to(tree: Tree, start: str, *, packages: bool) -> dict[str, list[str]]:
    """Shortest import chain from `start` to every module it reaches. With `packages`,
    importing a module also reaches the packages above it, which Python runs first."""
    chains = {start: [start]}
    queue = collections.deque([start])
    while queue:
        here = queue.popleft()
        nexts = list(tree.edges[here])
        parent = tree.parent(here) if packages else None
        if parent:
            nexts.append(parent)
        for there in nexts:
            if there not in chains:
                chains[there] = chains[here] + [there + (" (package)" if there == parent else "")]
                queue.append(there)
    return chains


def _plain(step: str) -> str:
    return step.removesuffix(" (package)")


def _in(tree: Tree, name: str, layer: Layer) -> bool:
    there = tree.layer_of(name)
    return there is not None and there.name == layer.name


def unplaced(tree: Tree) -> list[str]:
    out = []
    for m in tree.modules.values():
        layers = layers_of(m.path)
        if len(layers) != 1:
            out.append(f"{m.shown} is in {len(layers)} layers: {[layer.name for layer in layers]}")
    return out


def upward_imports(tree: Tree, layer: Layer) -> list[str]:
    """Imports in a layer's files of our modules in a layer it may not import."""
    allowed = {layer.name, *layer.may_import}
    out = []
    for name in sorted(tree.modules):
        if not _in(tree, name, layer):
            continue
        for target, line in tree.edges[name].items():
            there = tree.layer_of(target)
            if there is None or there.name not in allowed:
                out.append(f"{tree.modules[name].shown}:{line}: {name} -> {target} "
                           f"({there.name if there else 'no layer'})")
    return out


def forbidden_reach(tree: Tree, layer: Layer) -> list[str]:
    """Chains from a layer's modules to a banned package or to one of our modules in a
    layer it may not import, e.g. `stepstone.methods.a -> stepstone.methods.b -> mujoco`."""
    allowed = {layer.name, *layer.may_import}
    out = []
    for start in sorted(tree.modules):
        if not _in(tree, start, layer):
            continue
        seen = set()
        for mod, chain in _chain_to(tree, start, packages=True).items():
            there = tree.layer_of(mod)
            banned = _under(mod, layer.must_not_reach) or (
                f"the {there.name} layer" if there and there.name not in allowed else None)
            if banned and banned not in seen:
                seen.add(banned)
                out.append(f"{' -> '.join(chain)}  [{banned}]")
            for ext in tree.external[mod]:
                hit = _under(ext, layer.must_not_reach)
                if hit and hit not in seen:
                    seen.add(hit)
                    out.append(" -> ".join([*chain, ext]))
    return out


def direct_bans(tree: Tree, layer: Layer) -> list[str]:
    out = []
    for name in sorted(tree.modules):
        if not _in(tree, name, layer):
            continue
        for target, line in (*tree.edges[name].items(), *tree.external[name].items()):
            if _under(target, layer.must_not_import):
                out.append(f"{tree.modules[name].shown}:{line}: imports {target}")
    return out


def cycles(tree: Tree) -> list[str]:
    """One shortest cycle through each tangle of modules that import one another."""
    index, low, stack, on, sccs = {}, {}, [], set(), []

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in tree.edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            scc = []
            while True:
                w = stack.pop()
                on.discard(w)
                scc.append(w)
                if w == v:
                    break
            if len(scc) > 1:
                sccs.append(sorted(scc))

    for v in sorted(tree.modules):
        if v not in index:
            visit(v)
    out = []
    for scc in sorted(sccs):
        start, members = scc[0], set(scc)
        chains = {start: [start]}
        queue = collections.deque([start])
        while queue:
            here = queue.popleft()
            for there in tree.edges[here]:
                if there == start:
                    cyc = chains[here] + [start]
                    text = " -> ".join(f"{a} (line {tree.edges[a][b]})" for a, b in itertools.pairwise(cyc))
                    rest = sorted(members - set(cyc))
                    out.append(f"{text} -> {start}" + (f"; tangled with it: {', '.join(rest)}" if rest else ""))
                    queue.clear()
                    break
                if there in members and there not in chains:
                    chains[there] = chains[here] + [there]
                    queue.append(there)
    return out


TREE = scan(ROOT)

# Real violations, to be fixed in the files named (then remove the mark: the xfail is strict).
KNOWN: dict[tuple[str, str], str] = {}  # (check, layer) -> "file: chain"


def _param(check: str, layer: Layer):
    reason = KNOWN.get((check, layer.name))
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(layer, id=layer.name, marks=marks)


def test_every_module_is_in_exactly_one_layer():
    assert TREE.modules, "no sources found"
    assert unplaced(TREE) == []


def test_our_imports_name_modules_that_exist():
    assert TREE.unresolved == []


def test_no_import_cycles():
    found = cycles(TREE)
    assert not found, "import cycles (a function-level import counts):\n" + "\n".join(found)


@pytest.mark.parametrize("layer", [_param("imports", layer) for layer in LAYERS])
def test_a_layer_imports_only_the_layers_it_may(layer):
    found = upward_imports(TREE, layer)
    assert not found, f"{layer.name} may import {layer.may_import or 'nothing else'}:\n" + "\n".join(found)


@pytest.mark.parametrize("layer", [_param("reach", layer) for layer in LAYERS if layer.name != "commands"])
def test_a_layer_reaches_nothing_it_must_not(layer):
    found = forbidden_reach(TREE, layer)
    assert not found, f"{layer.name} must not reach {layer.must_not_reach}:\n" + "\n".join(found)


def test_web_imports_neither_the_simulator_nor_orm_rows():
    web = BY_NAME["web"]
    assert direct_bans(TREE, web) == []


def test_the_standalone_runner_imports_nothing_of_ours():
    assert direct_bans(TREE, BY_NAME["standalone"]) == []


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_the_checker_catches_indirect_imports_lazy_cycles_and_strays(tmp_path):
    _write(tmp_path, {
        "workers/stepstone/__init__.py": "",
        "workers/stepstone/errors.py": "",
        "workers/stepstone/methods/__init__.py": "",
        "workers/stepstone/methods/a.py": "from stepstone.methods import b\n",
        "workers/stepstone/methods/b.py": "def f():\n    import mujoco.batch\n",
        "workers/stepstone/methods/c.py": "from . import d\n",
        "workers/stepstone/methods/d.py": "def g():\n    from .c import x\n",
        "workers/stepstone/methods/e.py": "from ..tasks import thing\n",
        "workers/stepstone/tasks/__init__.py": "import sqlalchemy\nthing = 1\n",
        "workers/stepstone/stray.py": "",
        "backend/stepstone_service/__init__.py": "",
    })
    tree = scan(tmp_path)
    algorithms = BY_NAME["algorithms"]
    reach = forbidden_reach(tree, algorithms)
    assert "stepstone.methods.a -> stepstone.methods.b -> mujoco.batch" in reach
    assert "stepstone.methods.e -> stepstone.tasks  [the simulation layer]" in reach
    assert upward_imports(tree, algorithms) == [
        "workers/stepstone/methods/e.py:1: stepstone.methods.e -> stepstone.tasks (simulation)"]
    assert forbidden_reach(tree, BY_NAME["simulation"]) == ["stepstone.tasks -> sqlalchemy"]
    assert cycles(tree) == ["stepstone.methods.c (line 1) -> stepstone.methods.d (line 2) -> stepstone.methods.c"]
    assert unplaced(tree) == ["workers/stepstone/stray.py is in 0 layers: []"]
    assert tree.unresolved == []
