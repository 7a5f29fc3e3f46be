"""The orchestrator's layers, read from its imports (every import statement, those inside
functions too): a module imports only its own layer and the layers below it, no module
imports itself back through others, and the core knows no robot.

The layers, lowest first (docs/architecture.md draws them):

    common -> core -> system -> outputs -> run -> studies -> cli
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ORCH = ROOT / "orchestrator"
LAYERS = ("common", "core", "system", "outputs", "run", "studies", "cli")
#: the packages beside the orchestrator that each layer may use: the core may build and
#: load FMUs (robocosim.fmus' build tools and unit table) but knows no robot model or law
OUTSIDE = {"core": {"fmus"}, "common": set()}


def _module(path: Path) -> str:
    parts = list(path.relative_to(ORCH).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(["robocosim", "orchestrator", *parts])


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every import in `path`."""
    mod = _module(path)
    package = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            found.append((node.lineno, base))
            found += [(node.lineno, f"{base}.{a.name}") for a in node.names]
    return found


def _layer(module: str) -> str | None:
    parts = module.split(".")
    if parts[:2] == ["robocosim", "orchestrator"] and len(parts) > 2:
        return parts[2] if parts[2] in LAYERS else None
    return None


MODULES = sorted(p for p in ORCH.rglob("*.py") if "_build" not in p.parts)


def test_every_module_lives_in_a_layer():
    loose = [p.relative_to(ROOT).as_posix() for p in MODULES
             if p.parent == ORCH and p.name != "__init__.py"]
    assert loose == [], "modules outside the layer folders"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: p.relative_to(ORCH).as_posix())
def test_a_module_imports_nothing_of_a_higher_layer(path):
    own = _layer(_module(path))
    if own is None:
        return  # orchestrator/__init__.py
    rank = LAYERS.index(own)
    upward = [f"line {line}: {target}" for line, target in _imports(path)
              if _layer(target) is not None and LAYERS.index(_layer(target)) > rank]
    assert upward == [], f"{own} imports a higher layer"
    if own in OUTSIDE:
        foreign = [f"line {line}: {target}" for line, target in _imports(path)
                   if target.startswith("robocosim.") and _layer(target) is None
                   and target.split(".")[1] not in {"orchestrator", "__version__",
                                                    *OUTSIDE[own]}]
        assert foreign == [], f"{own} imports outside its reach"


def test_no_module_imports_itself_back():
    edges = {_module(p): {t for _, t in _imports(p)} for p in MODULES}
    names = set(edges)
    graph = {m: {t for t in ts if t in names and t != m} for m, ts in edges.items()}

    def reaches(start):
        seen, todo = set(), [start]
        while todo:
            for nxt in graph[todo.pop()]:
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen

    circles = sorted(m for m in graph if m in reaches(m))
    assert circles == [], "modules in an import circle"


def test_the_core_knows_no_arm_and_no_path():
    """No link length, joint start or path parameter is named in the core's code (the
    names may appear in a docstring's example only)."""
    names = re.compile(r"\b(l1|l2|q1_start|q2_start|qd1_start|qd2_start|path_\w+)\b")
    hits = []
    for path in (ORCH / "core").rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Name) and names.fullmatch(node.id):
                hits.append(f"{path.name}:{node.lineno} {node.id}")
            elif isinstance(node, ast.Constant) and isinstance(node.value, str) \
                    and names.fullmatch(node.value):
                hits.append(f"{path.name}:{node.lineno} '{node.value}'")
    assert hits == []
