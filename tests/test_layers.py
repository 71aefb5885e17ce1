"""The package layers import only downward (docs/architecture.md).

An AST walk over every module of ``pygen`` and ``host_sim``: each project import must
name a layer at or below the importing module's own, and no project import may sit
inside a function (a lazy import is how a cycle hides).
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Bottom to top; a module may import its own layer and any layer before it.
LAYERS = (
    "pygen.core",
    "pygen.design",
    "pygen.codegen",
    "pygen.toolchain",
    "host_sim",
    "pygen.analysis",
    "pygen.api",
    "pygen.cli",
)


def layer_of(module: str) -> int | None:
    """Index in LAYERS of the layer holding ``module``; None for the bare ``pygen`` package."""
    for i, layer in enumerate(LAYERS):
        if module == layer or module.startswith(layer + "."):
            return i
    return None


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_imports(tree: ast.AST, module: str, package: bool) -> list[tuple[int, str, bool]]:
    """(line, imported module, inside a function) for every import of pygen or host_sim."""
    found: list[tuple[int, str, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            targets: list[str] = []
            if isinstance(child, ast.Import):
                targets = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = module.split(".") if package else module.split(".")[:-1]
                    base = base[: len(base) - (child.level - 1)]
                    head = ".".join(base + ([child.module] if child.module else []))
                else:
                    head = child.module or ""
                targets = [head] + [f"{head}.{a.name}" for a in child.names]
            for t in targets:
                if t.split(".")[0] in ("pygen", "host_sim"):
                    found.append((child.lineno, t, in_function))
            visit(child, nested)

    visit(tree, False)
    return found


def source_files() -> list[Path]:
    return sorted(p for d in ("pygen", "host_sim") for p in (ROOT / d).rglob("*.py"))


def violations(path: Path) -> list[str]:
    module = module_name(path)
    own = layer_of(module)
    tree = ast.parse(path.read_text(), filename=str(path))
    problems = []
    for line, target, in_function in project_imports(tree, module, path.name == "__init__.py"):
        where = f"{path.relative_to(ROOT)}:{line}"
        if in_function:
            problems.append(f"{where}: imports {target} inside a function")
        theirs = layer_of(target)
        if own is not None and theirs is not None and theirs > own:
            problems.append(f"{where}: {LAYERS[own]} imports {target} from the higher layer {LAYERS[theirs]}")
    return problems


def test_every_module_belongs_to_a_layer():
    stray = [module_name(p) for p in source_files() if layer_of(module_name(p)) is None and module_name(p) != "pygen"]
    assert stray == []


def test_imports_go_down_only():
    """One test over every source file; the message lists every upward or lazy import."""
    problems = [p for path in source_files() for p in violations(path)]
    assert problems == [], "\n".join(problems)


def test_the_check_catches_an_upward_and_a_lazy_import(tmp_path):
    # The rule itself must be able to fail: a core module importing analysis, and a lazy import.
    fake = ROOT / "pygen" / "core" / "_layer_probe.py"
    tree = ast.parse("from pygen.analysis.report import x\ndef f():\n    from pygen.core import errors\n")
    found = project_imports(tree, "pygen.core._layer_probe", False)
    assert [(line, lazy) for line, _, lazy in found] == [(1, False), (1, False), (3, True), (3, True)]
    assert layer_of("pygen.analysis.report") > layer_of(module_name(fake))
