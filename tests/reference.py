"""The pinned scene of the backend tests (tests/data/reference_scene.toml)."""
from pathlib import Path

REFERENCE_SCENE = Path(__file__).parent / "data" / "reference_scene.toml"
