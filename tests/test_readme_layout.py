"""The README's Layout section names every module of the four packages."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("common", "worlds", "services", "pico")


def layout_section(readme: str) -> str:
    start = readme.index("## Layout")
    return readme[start : readme.index("\n## ", start + 1)]


def unnamed_modules(package: Path, layout: str) -> list[str]:
    """The modules under ``package`` (not ``__init__``/``__main__``) the text does not name."""
    return [
        str(path.relative_to(package.parent))
        for path in sorted(package.rglob("*.py"))
        if path.name not in ("__init__.py", "__main__.py") and path.name not in layout
    ]


def test_a_module_left_out_of_the_layout_is_found(tmp_path):
    (tmp_path / "pkg").mkdir()
    for name in ("__init__.py", "named.py", "forgotten.py"):
        (tmp_path / "pkg" / name).write_text("")
    assert unnamed_modules(tmp_path / "pkg", "pkg/  named.py (what it does)") == [
        "pkg/forgotten.py"
    ]


@pytest.mark.parametrize("package", PACKAGES)
def test_the_layout_names_every_module(package):
    layout = layout_section((ROOT / "README.md").read_text())
    assert not unnamed_modules(ROOT / package, layout)
