"""Where the external codes' templates live: `foam_case/` (the OpenFOAM case) and
`dem_inputs/` (the LAMMPS input).

Both directories sit at the top of the repository (the project's layout) and are mapped
into the wheel as the data-only packages ``harness.foam_case`` and ``harness.dem_inputs``
(pyproject.toml, ``package-dir``). Installed, they are read with ``importlib.resources``;
run from a checkout that was not installed, from the checkout itself.
"""
from __future__ import annotations

import importlib.resources
from pathlib import Path

NAMES = ("foam_case", "dem_inputs")
_CHECKOUT = Path(__file__).resolve().parents[1]


def template_dir(name: str) -> Path:
    """The directory of template set `name` ("foam_case" or "dem_inputs") as a real path."""
    if name not in NAMES:
        raise ValueError(f"unknown template set {name!r}; one of {', '.join(NAMES)}")
    try:
        root = importlib.resources.files(f"harness.{name}")
    except ModuleNotFoundError:
        root = None
    if root is not None:
        path = Path(str(root))
        if path.is_dir():
            return path
    path = _CHECKOUT / name
    if path.is_dir():
        return path
    raise FileNotFoundError(f"the {name}/ templates are missing: neither installed as "
                            f"harness.{name} nor at {path}; reinstall sandflow")


def read_template(name: str, rel: str) -> str:
    """The text of file `rel` of template set `name`."""
    return (template_dir(name) / rel).read_text()
