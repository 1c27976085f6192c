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


def test_the_run_directory_table_of_docs_rundir_md_is_the_packages():
    from harness.output import readme
    text = (ROOT / "docs" / "rundir.md").read_text()
    block = text.split(readme.BEGIN)[1].split(readme.END)[0]
    assert block.strip() == readme.markdown().strip(), \
        "regenerate: python -m harness.output.readme"
