"""The layer rule (docs/architecture.md) is a test: the import-linter contracts of pyproject.toml
hold for the package, and a wrong-way import breaks them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "offset_tracking"


def lint_imports(config: Path, source: Path) -> subprocess.CompletedProcess:
    """Run import-linter on the package found under ``source`` with the contracts of ``config``."""
    env = {**os.environ, "PYTHONPATH": str(source)}
    code = "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"
    return subprocess.run([sys.executable, "-c", code, str(config), "--no-cache", "--no-logo"], cwd=source,
                          env=env, capture_output=True, text=True, timeout=120)


def test_the_package_keeps_its_import_contracts():
    out = lint_imports(ROOT / "pyproject.toml", ROOT / "src")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "2 kept, 0 broken" in out.stdout


@pytest.mark.parametrize("module, wrong_way", [
    ("geometry/tracker.py", "from ..simulation import simulate"),  # the lowest layer reaching up
    ("controllers/base.py", "from ..io import tables"),  # siblings of one layer
    ("controllers/preview.py", "from .nmpc import NMPC"),  # two independent law families
])
def test_a_wrong_way_import_breaks_the_contract(tmp_path, module, wrong_way):
    copy = tmp_path / "src" / "offset_tracking"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    target = copy / module
    target.write_text(target.read_text(encoding="utf-8") + f"\n{wrong_way}  # noqa\n", encoding="utf-8")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    out = lint_imports(tmp_path / "pyproject.toml", tmp_path / "src")
    assert out.returncode != 0
    assert "BROKEN" in out.stdout and "0 broken" not in out.stdout, out.stdout
    importer = "offset_tracking." + module.removesuffix(".py").replace("/", ".")
    assert importer in out.stdout, out.stdout
