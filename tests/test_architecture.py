"""The architecture is checked, not promised: import-linter's contracts (pyproject.toml:
backends never import each other; physics < scene < wind < grains < coupling < runner <
cli) and ruff (pyflakes and pycodestyle errors) pass on the whole code base."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def _tool(name: str) -> str:
    exe = BIN / name if (BIN / name).exists() else shutil.which(name)
    if exe is None:
        pytest.fail(f"{name} is not installed (pip install -e '.[test]' installs it)")
    return str(exe)


def test_import_contracts_are_kept():
    proc = subprocess.run([_tool("lint-imports")], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "2 kept, 0 broken" in proc.stdout


def test_ruff_passes():
    proc = subprocess.run([_tool("ruff"), "check", "harness", "tests", "scripts"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
