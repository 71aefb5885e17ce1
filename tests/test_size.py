"""The size rule and the docstring rule of the house style (/work/shared/STYLE.md).

An AST walk over every module of ``pygen`` and ``host_sim``:

- no module over :data:`MAX_MODULE_LINES` lines and no function over
  :data:`MAX_FUNCTION_LINES` lines (its docstring not counted) unless it states why, with the marker ``Long:``
  followed by the reason, in the module docstring (a module) or in the function's
  docstring or a comment on the line above its ``def`` / first decorator (a function);
- every public name has a docstring: module-level functions and classes, and the
  public methods of public classes (``__init__`` and other dunders excepted).
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80
# "Long:" and at least a few words of reason after it.
_REASON = re.compile(r"Long:\s*\S+(\s+\S+){3,}")


def source_files() -> list[Path]:
    return sorted(p for d in ("pygen", "host_sim") for p in (ROOT / d).rglob("*.py"))


def function_lines(node: ast.AST) -> int:
    """Lines of a function, its docstring not counted (numpydoc is asked for, not penalised)."""
    length = node.end_lineno - node.lineno + 1
    first = node.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        length -= first.end_lineno - first.lineno + 1
    return length


def _has_reason(text: str | None) -> bool:
    return bool(text and _REASON.search(text))


def _comment_above(lines: list[str], node: ast.AST) -> str:
    """The comment lines right above a def (or its first decorator)."""
    first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
    out: list[str] = []
    i = first - 2
    while i >= 0 and lines[i].strip().startswith("#"):
        out.insert(0, lines[i].strip().lstrip("#"))
        i -= 1
    return " ".join(out)


def size_problems(path: Path, root: Path = ROOT) -> list[str]:
    """Modules and functions over the limits without a stated reason."""
    text = path.read_text()
    lines = text.splitlines()
    tree = ast.parse(text, filename=str(path))
    where = path.relative_to(root)
    problems = []
    if len(lines) > MAX_MODULE_LINES and not _has_reason(ast.get_docstring(tree)):
        problems.append(f"{where}: {len(lines)} lines, no 'Long:' reason in the module docstring")
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = function_lines(node)
            if length > MAX_FUNCTION_LINES and not (
                _has_reason(ast.get_docstring(node)) or _has_reason(_comment_above(lines, node))
            ):
                problems.append(f"{where}:{node.lineno}: {node.name} is {length} lines, no 'Long:' reason")
    return problems


def _public(name: str) -> bool:
    return not name.startswith("_")


def docstring_problems(path: Path, root: Path = ROOT) -> list[str]:
    """Public module-level functions and classes, and public methods of public classes, without a docstring."""
    tree = ast.parse(path.read_text(), filename=str(path))
    where = path.relative_to(root)
    problems = []
    if ast.get_docstring(tree) is None:
        problems.append(f"{where}: no module docstring")
    for node in tree.body:
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) or not _public(node.name):
            continue
        if ast.get_docstring(node) is None:
            problems.append(f"{where}:{node.lineno}: {node.name}")
        if isinstance(node, ast.ClassDef):
            for item in node.body:
                if (isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)) and _public(item.name)
                        and ast.get_docstring(item) is None):
                    problems.append(f"{where}:{item.lineno}: {node.name}.{item.name}")
    return problems


def test_there_are_sources_to_check():
    assert len(source_files()) > 50


def test_modules_and_functions_are_small_or_say_why():
    """One test over every source file; the message lists every offending module and function."""
    problems = [p for path in source_files() for p in size_problems(path)]
    assert problems == [], "\n".join(problems)


def test_public_names_have_docstrings():
    """One test over every source file; the message lists every public name without a docstring."""
    problems = [p for path in source_files() for p in docstring_problems(path)]
    assert problems == [], "missing docstrings:\n" + "\n".join(problems)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "m.py"
    path.write_text(text)
    return path


def _long_function(head: str = "", doc: str = "x") -> str:
    body = "".join(f"    a{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    return f'"""Module."""\n{head}def f():\n    """{doc}"""\n{body}'


@pytest.mark.parametrize(
    "text, flagged",
    [
        (_long_function(), True),
        (_long_function(doc="Long: one table of independent rules, kept together."), False),
        (_long_function(doc="Long:"), True),  # a marker without a reason is not a reason
        (_long_function(head="# Long: one state machine; its states read best in one place.\n"), False),
        (_long_function(head="# Long: the reason sits above the decorator.\n@staticmethod\n"), False),
        ('"""Module."""\n' + "x = 1\n" * MAX_MODULE_LINES, True),
        ('"""Module.\n\nLong: one stage whose rules are looked up by key.\n"""\n' + "x = 1\n" * MAX_MODULE_LINES,
         False),
        ('"""Module."""\ndef f():\n    """Short."""\n    return 1\n', False),
        # a long numpydoc docstring does not make a function long
        ('"""Module."""\ndef f():\n    """Doc.\n' + "    text\n" * MAX_FUNCTION_LINES + '    """\n    return 1\n',
         False),
    ],
)
def test_size_check_flags_what_it_should(tmp_path, text, flagged):
    assert bool(size_problems(_write(tmp_path, text), tmp_path)) is flagged


@pytest.mark.parametrize(
    "text, missing",
    [
        ('"""M."""\ndef f():\n    return 1\n', ["f"]),
        ('"""M."""\ndef _f():\n    return 1\n', []),
        ('"""M."""\nclass C:\n    """C."""\n    def go(self):\n        pass\n    def _h(self):\n        pass\n',
         ["C.go"]),
        ('"""M."""\nclass C:\n    """C."""\n    def __init__(self):\n        pass\n', []),
        ('def f():\n    """F."""\n', ["no module docstring"]),
    ],
)
def test_docstring_check_flags_what_it_should(tmp_path, text, missing):
    found = docstring_problems(_write(tmp_path, text), tmp_path)
    assert [p.split(": ", 1)[1] for p in found] == missing
