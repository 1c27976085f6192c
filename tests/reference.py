"""The pinned scene of the backend tests (tests/data/reference_scene.toml)."""
from pathlib import Path

REFERENCE_SCENE = Path(__file__).parent / "data" / "reference_scene.toml"


def exit_code_of(run_dir) -> int:
    """The exit code ``sandflow run`` owes the finished run in ``run_dir``: 0 for a result,
    NO_RESULT_EXIT (4) for one without (its summary.json says converged false)."""
    import json
    from harness.errors import NO_RESULT_EXIT
    summary = json.loads((Path(run_dir) / "summary.json").read_text())
    return 0 if summary["converged"] else NO_RESULT_EXIT
