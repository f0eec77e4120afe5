"""The code's shape: every function of the four packages fits on a screen."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("common", "worlds", "services", "pico")
MAX_LINES = 60  # from ``def`` to the last line, docstring included


def long_functions(path: Path, limit: int = MAX_LINES) -> list[str]:
    """``LINE NAME (N lines)`` for each function in ``path`` longer than ``limit`` lines."""
    tree = ast.parse(path.read_text(), filename=str(path))
    return [
        f"{node.lineno} {node.name} ({length} lines)"
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and (length := node.end_lineno - node.lineno + 1) > limit
    ]


def test_the_check_finds_a_function_one_line_too_long(tmp_path):
    def lines(count: int, indent: str) -> str:
        return "\n".join(f"{indent}x{k} = {k}" for k in range(count))

    path = tmp_path / "m.py"
    # a method of 60 lines (its def and 59 more) passes, a function of 61 does not
    fits = f"class C:\n    def fits(self):\n{lines(MAX_LINES - 1, '        ')}\n"
    path.write_text(fits + f"\n\nasync def too_long():\n{lines(MAX_LINES, '    ')}\n")
    assert [f.split()[1] for f in long_functions(path)] == ["too_long"]


@pytest.mark.parametrize("package", PACKAGES)
def test_no_function_is_longer_than_a_screen(package):
    found = [
        f"{path.relative_to(ROOT)}:{f}"
        for path in sorted((ROOT / package).rglob("*.py"))
        for f in long_functions(path)
    ]
    assert not found, "\n".join(found)
