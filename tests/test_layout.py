"""The source layout DESIGN §2 asks for: packages by layer, no module over 500 lines, and no
private name imported from another package (each package's private parts stay its own)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("desim", "radio", "rhgn", "behaviours", "analysis")
MAX_LINES = 500


def _modules() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")
                  if "__pycache__" not in p.parts)


def _dotted(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _package(dotted: str) -> str:
    """The package a module belongs to: itself for a package, else its parent."""
    path = ROOT.joinpath(*dotted.split("."))
    return dotted if path.is_dir() else dotted.rpartition(".")[0]


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _private_imports(path: Path) -> list[str]:
    """`from X import _name` and `import X._name` where X lies in another package."""
    here = _package(_dotted(path)) if path.name != "__init__.py" else _dotted(path)
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] not in PACKAGES:
                continue
            for alias in node.names:
                target = f"{node.module}.{alias.name}"
                owner = _package(target) if (ROOT.joinpath(*target.split("."))).is_dir() \
                    else _package(node.module)
                private = _is_private(alias.name) or any(
                    _is_private(p) for p in node.module.split("."))
                if private and owner != here:
                    found.append(f"line {node.lineno}: from {node.module} import {alias.name}")
        elif isinstance(node, ast.Import):
            for alias in node.names:
                parts = alias.name.split(".")
                if parts[0] in PACKAGES and any(_is_private(p) for p in parts) \
                        and _package(alias.name.rpartition(".")[0] or alias.name) != here:
                    found.append(f"line {node.lineno}: import {alias.name}")
    return found


def test_desim_is_laid_out_in_layer_packages() -> None:
    for sub in ("core", "net", "sensing", "record", "scenario", "experiments", "cli"):
        assert (ROOT / "desim" / sub / "__init__.py").is_file(), sub
    for sub in ("propagation", "mac"):
        assert (ROOT / "radio" / sub / "__init__.py").is_file(), sub
    flat = sorted(p.name for p in (ROOT / "desim").glob("*.py"))
    assert flat == ["__init__.py", "__main__.py", "errors.py"], flat


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_is_longer_than_500_lines(path: Path) -> None:
    lines = len(path.read_text().splitlines())
    assert lines <= MAX_LINES, f"{path.relative_to(ROOT)}: {lines} lines"


def test_no_private_name_is_imported_across_packages() -> None:
    problems = {str(p.relative_to(ROOT)): found for p in _modules() if (found := _private_imports(p))}
    assert not problems, problems


def test_the_private_import_check_finds_one() -> None:
    """The check itself: a cross-package private import in a scratch module is reported."""
    scratch = ROOT / "desim" / "core" / "_layout_probe.py"
    scratch.write_text("from radio._kernels import capture\nfrom desim.core.compose import primary_pair\n")
    try:
        assert _private_imports(scratch) == ["line 1: from radio._kernels import capture"]
    finally:
        scratch.unlink()


def test_pyproject_installs_every_package() -> None:
    """A non-editable install gets every sub-package: pyproject's explicit list names them all."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {_dotted(p) for pkg in PACKAGES for p in (ROOT / pkg).rglob("__init__.py")
             if "__pycache__" not in p.parts}
    assert found <= listed, sorted(found - listed)
