"""The architecture table of docs/design.md ("Architecture"), held to the code's imports.

Every import inside ``orchestrator/`` goes to the same package or to an earlier layer; no two modules
import each other in a circle; ``plant_fmu`` and ``controller_fmu`` (what goes into the FMUs) never import
the host, and ``plant_fmu`` never imports ``controller_fmu``.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

#: the layers of docs/design.md, "Architecture", first to last (a package imports only from earlier rows)
LAYERS = (
    ("errors", "interrupt", "safe_write", "suggest", "user_files", "version"),
    ("fmu",), ("model",), ("build",), ("paper",), ("results",), ("cosim",), ("systems",), ("campaign",),
    ("suite",), ("cli",),
)
LAYER = {name: i for i, names in enumerate(LAYERS) for name in names}


def _modules(package: str) -> dict[str, Path]:
    out = {}
    for p in sorted((REPO / package).rglob("*.py")):
        name = ".".join(p.relative_to(REPO).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = p
    return out


def _imports(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The repository modules that module ``name`` imports (relative imports resolved)."""
    base = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            mod = ".".join(base[:len(base) - node.level + 1] + [node.module or ""]).strip(".") if node.level \
                else (node.module or "")
            for alias in node.names:
                full = f"{mod}.{alias.name}"
                out.add(full if full in known else mod)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m in known and m != name}


def _layer(module: str) -> int:
    parts = module.split(".")
    assert len(parts) > 1 and parts[1] in LAYER, f"{module}: not in a layer of the architecture table"
    return LAYER[parts[1]]


def test_every_orchestrator_module_is_in_a_layer_and_imports_only_earlier_layers_or_its_own_package():
    known = {**_modules("orchestrator"), **_modules("plant_fmu"), **_modules("controller_fmu")}
    up = []
    for name, path in known.items():
        if not name.startswith("orchestrator.") or name == "orchestrator":
            continue
        for target in _imports(name, path, known):
            if target.startswith("orchestrator.") and _layer(target) > _layer(name):
                up.append(f"{name} -> {target}")
    assert up == []


def test_no_import_circle_between_modules():
    known = {**_modules("orchestrator"), **_modules("plant_fmu"), **_modules("controller_fmu")}
    graph = {n: _imports(n, p, known) - {"orchestrator"} for n, p in known.items()}
    state: dict[str, int] = {}

    def visit(node: str, stack: list[str]) -> list[str] | None:
        state[node] = 1
        for nxt in graph[node]:
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt] if nxt in stack else [node, nxt]
            if nxt not in state:
                found = visit(nxt, stack + [nxt])
                if found:
                    return found
        state[node] = 2
        return None

    for start in graph:
        if start not in state:
            circle = visit(start, [start])
            assert circle is None, " -> ".join(circle)


def test_the_fmu_packages_never_import_the_host():
    known = {**_modules("orchestrator"), **_modules("plant_fmu"), **_modules("controller_fmu")}
    for package, forbidden in (("plant_fmu", ("orchestrator", "controller_fmu")),
                               ("controller_fmu", ("orchestrator",))):
        for name, path in _modules(package).items():
            bad = [t for t in _imports(name, path, known) if t.split(".")[0] in forbidden]
            assert bad == [], f"{name} imports {bad}"
