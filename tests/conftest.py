"""Shared test set-up.

Tests that need an external code are marked ``openfoam`` or ``lammps``. Locally they skip
with a reason when the code is absent; in CI (CI=true) such a skip is turned into a
failure, because there the code must be installed.
"""
from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import pytest

IN_CI = os.environ.get("CI", "").lower() == "true"

# the suite's own cache of settled beds (harness/grains/native/bed_cache.py): the many runs
# of the same tiny or quick bed settle it once, and nothing is left in ~/.cache
if "SANDFLOW_BED_CACHE" not in os.environ:
    os.environ["SANDFLOW_BED_CACHE"] = tempfile.mkdtemp(prefix="sandflow-beds-")
    atexit.register(shutil.rmtree, os.environ["SANDFLOW_BED_CACHE"], True)
# saturated starts (harness/coupling/saturated.py) off unless a test turns them on: a run
# from rest must stay a run from rest whatever another test or the user's cache kept
if "SANDFLOW_STATE_CACHE" not in os.environ:
    os.environ["SANDFLOW_STATE_CACHE"] = "off"
# one process per run unless a test asks for copies (--copies' default is auto)
os.environ.setdefault("SANDFLOW_COPIES", "1")
EXTERNAL_MARKS = ("openfoam", "lammps")


def openfoam_available() -> bool:
    return shutil.which("simpleFoam") is not None


def lammps_available() -> bool:
    try:
        from harness.grains.lammps_env import import_lammps  # noqa: F401
        import_lammps()
        return True
    except Exception:
        return False


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    if IN_CI and rep.skipped and any(item.get_closest_marker(m) for m in EXTERNAL_MARKS):
        rep.outcome = "failed"
        reason = rep.longrepr[2] if isinstance(rep.longrepr, tuple) else str(rep.longrepr)
        rep.longrepr = f"skipped in CI, which must run it: {reason}"


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("openfoam") and not openfoam_available():
            item.add_marker(pytest.mark.skip(reason="OpenFOAM not installed (simpleFoam "
                                             "not on PATH): apt-get install -y openfoam"))
        if item.get_closest_marker("lammps") and not lammps_available():
            item.add_marker(pytest.mark.skip(reason='LAMMPS not installed: pip install '
                                             '"lammps[mpi]"'))
