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


#: the tiny scenes of the suite's runs (a second or so each), on `quick`: 60 grains on a
#: 20-cell column. Each test adds what it varies (the cap, the seeded start, the figures).
TINY_CONCURRENT = ["bed.grains=60", "fluid.cells=20", "dem.settle_time=0.05",
                   "dem.check_interval=0.01", "coupling.mode=concurrent",
                   "coupling.exchange_interval=0.0025", "coupling.spin_up=0.02"]
TINY_ALTERNATING = ["coupling.mode=alternating", "bed.grains=60", "fluid.cells=20",
                    "dem.max_time=0.02", "dem.check_interval=0.01", "dem.settle_time=0.05",
                    "output.figures=false"]


def sets(overrides) -> list[str]:
    """``--set`` arguments for a list of key=value overrides."""
    return [a for s in overrides for a in ("--set", s)]
