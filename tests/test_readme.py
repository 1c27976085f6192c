"""The scene reference (docs/scene.md) is the model's own metadata, so it cannot drift."""
from pathlib import Path

from harness.scene.reference import markdown

ROOT = Path(__file__).resolve().parents[1]


def test_readme_scene_reference_is_current():
    text = (ROOT / "docs" / "scene.md").read_text()
    block = text.split("<!-- scene-reference:begin -->")[1].split("<!-- scene-reference:end -->")[0]
    assert block.strip() == markdown().strip(), "regenerate: python -m harness.scene.reference"


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    cmd = "bash scripts/setup.sh --tests && .venv/bin/python -m pytest -q -ra"
    assert cmd in readme and cmd in ci
