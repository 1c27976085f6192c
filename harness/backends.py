"""Which backend names exist and how to build them. The coupler never imports a backend;
the command line picks them here. Each import is lazy: an absent optional dependency
becomes a clear error with an install hint, not an ImportError traceback."""
from __future__ import annotations

import importlib

from .errors import SceneError

FLUID = {
    "native": ("harness.wind.native", "NativeWind", "built in"),
    "openfoam": ("harness.wind.openfoam", "OpenFOAMWind",
                 ('pip install "sandflow[openfoam]" and apt-get install -y openfoam '
                  "(Debian package, OpenFOAM v1912)")),
}
DEM = {
    "native": ("harness.grains.native", "NativeDEM", "built in"),
    "lammps": ("harness.grains.lammps", "LammpsDEM", 'pip install "sandflow[lammps]"'),
}


def check_names(fluid: str, dem: str) -> None:
    """Both backend names exist (a grain backend is named even when a scene has no grains:
    a typo is bad input either way)."""
    for table, kind, name in ((FLUID, "fluid", fluid), (DEM, "dem", dem)):
        if name not in table:
            raise SceneError(f"--{kind} {name}: unknown backend; choose one of "
                             f"{', '.join(table)}", f"--{kind}", name)


def _load(table: dict, kind: str, name: str):
    if name not in table:
        raise SceneError(f"--{kind} {name}: unknown backend; choose one of {', '.join(table)}",
                         f"--{kind}", name)
    module, cls, hint = table[name]
    try:
        return getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError) as exc:
        raise SceneError(f"--{kind} {name}: this backend is not available here ({exc}); "
                         f"install: {hint}", f"--{kind}", name) from None


def wind_solver(name: str, scene, **kwargs):
    return _load(FLUID, "fluid", name)(scene, **kwargs)


def grain_solver(name: str, scene, column, **kwargs):
    return _load(DEM, "dem", name)(scene, column, **kwargs)
