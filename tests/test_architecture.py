"""The layer rules of ARCHITECTURE.md, read from the imports of every module (those inside functions too).

- the pure cores import no simulator, link, camera source, runtime, API, CLI or dashboard module;
- each layer imports only its own and lower layers;
- nothing but the CLIs, scripts and tests imports the simulator (``onboard.sim``);
- no import cycle between packages (``onboard``'s sub-packages, ``ftground``'s, ``web``).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("onboard", "ftground", "web")

#: layer of each node (a node: ``onboard.X``, ``ftground.X`` or ``web``); lower imports nothing higher
LAYERS: dict[str, int] = {
    # 0: foundations: messages, parameters, topics, typed commands, constants
    "onboard.constants": 0, "onboard.msgs": 0, "onboard.params": 0, "onboard.topics": 0, "onboard.commands": 0,
    "onboard.statedir": 0, "onboard.files": 0,
    # 1: the pure cores
    "onboard.flight": 1, "onboard.fdi": 1, "onboard.vision": 1, "onboard.landing": 1, "onboard.mission": 1,
    # 2: the interfaces of the outside world and the thread-free flight core
    "onboard.links": 2, "onboard.sources": 2, "onboard.bus": 2, "onboard.log": 2, "onboard.log_foxglove": 2,
    "onboard.core": 2,
    # 3: the real-time runtime
    "onboard.rt": 3,
    # 4: the onboard API and its client
    "onboard.api": 4, "onboard.client": 4,
    # 5: command lines and the dashboard; ground-side libraries used by them
    "onboard.cli": 5, "ftground": 5, "web": 5,
}
#: the simulator plays the far ends; it may use anything up to the runtime, and only these may import it
SIMULATOR = "onboard.sim"
SIM_LAYER = 3
MAY_IMPORT_SIMULATOR = ("onboard.cli", "ftground.cli", "ftground.campaign")  # campaign: flies many
PURE_CORES = [n for n, layer in LAYERS.items() if layer == 1]


def _node(module: str) -> str:
    parts = module.split(".")
    if parts[0] == "web":
        return "web"
    return ".".join(parts[:2])


def _layer(node: str) -> int:
    if node == SIMULATOR:
        return SIM_LAYER
    return LAYERS.get(node, LAYERS.get(node.split(".")[0], -1))


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[str, int]]:
    """(imported module, line) for every import in ``path``, relative ones resolved, inside functions too."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((mod, node.lineno))
            out += [(f"{mod}.{a.name}", node.lineno) for a in node.names]  # "from onboard import sim"
    return [(m, line) for m, line in out if m.split(".")[0] in PACKAGES]


def _project_modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            mods[_module_name(path)] = path
    return mods


MODULES = _project_modules()


def _real(module: str) -> str | None:
    """The project module an import names (``from onboard import sim`` names onboard.sim), None if none."""
    while module and module not in MODULES:
        module = module.rpartition(".")[0]
    return module or None


EDGES: list[tuple[str, str, str, int]] = []  # (from module, to module, file, line)
for _mod, _path in MODULES.items():
    for _imp, _line in _imports(_path):
        _to = _real(_imp)
        if _to is not None and _to != _mod:
            EDGES.append((_mod, _to, str(_path.relative_to(ROOT)), _line))


def test_the_import_graph_was_read():
    assert len(MODULES) > 50 and len(EDGES) > 150
    assert any(f == "onboard.rt" and t.startswith("onboard.core") for f, t, _, _ in EDGES)
    assert ("onboard.cli", "onboard.sim.realtime") in {(f, t) for f, t, _, _ in EDGES}  # a function-level import


def test_every_node_has_a_layer():
    nodes = {_node(m) for m in MODULES} - {"onboard", "ftground"}
    assert not [n for n in nodes if n != SIMULATOR and _layer(n) < 0], "add new packages to LAYERS (ARCHITECTURE.md)"


@pytest.mark.parametrize("core", PURE_CORES)
def test_pure_cores_import_only_foundations_and_cores(core):
    bad = [f"{file}:{line} imports {to}" for frm, to, file, line in EDGES
           if _node(frm) == core and _node(to) != core and _layer(_node(to)) not in (0, 1)]
    assert not bad, "\n".join(bad)


def test_layers_import_only_their_own_and_lower_layers():
    bad = []
    for frm, to, file, line in EDGES:
        a, b = _node(frm), _node(to)
        if a == b or a in ("onboard", "ftground") or b in ("onboard", "ftground"):
            continue
        if b == SIMULATOR:
            continue  # its own rule below
        if _layer(b) > _layer(a):
            bad.append(f"{file}:{line}: {frm} (layer {_layer(a)}) imports {to} (layer {_layer(b)})")
    assert not bad, "\n".join(bad)


def test_only_command_lines_import_the_simulator():
    bad = [f"{file}:{line}: {frm} imports {to}" for frm, to, file, line in EDGES
           if _node(to) == SIMULATOR and _node(frm) != SIMULATOR and not frm.startswith(MAY_IMPORT_SIMULATOR)]
    assert not bad, "\n".join(bad)


def _cycles(edges: list[tuple[str, str, str]]) -> list[str]:
    graph: dict[str, set[str]] = defaultdict(set)
    where: dict[tuple[str, str], str] = {}
    for a, b, at in edges:
        if a != b:
            graph[a].add(b)
            where.setdefault((a, b), at)
    cycles, state = [], {}

    def visit(n: str, stack: list[str]) -> None:
        state[n] = 1
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                cyc = stack[stack.index(m):] + [m]
                cycles.append(" -> ".join(cyc) + "  (" + ", ".join(where[(cyc[i], cyc[i + 1])]
                                                                    for i in range(len(cyc) - 1)) + ")")
            elif m not in state:
                visit(m, stack + [m])
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n, [n])
    return cycles


def test_no_import_cycle_between_packages():
    sub = [(_node(f), _node(t), f"{file}:{line}") for f, t, file, line in EDGES
           if _node(f) not in ("onboard", "ftground") and _node(t) not in ("onboard", "ftground")]
    top = [(f.split(".")[0], t.split(".")[0], f"{file}:{line}") for f, t, file, line in EDGES]
    cycles = _cycles(sub) + _cycles(top)
    assert not cycles, "\n".join(cycles)
