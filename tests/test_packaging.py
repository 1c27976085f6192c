"""The wheel is the whole program: installed in a clean venv outside the checkout it runs
the native default, refuses an absent optional backend with exit 2 and the install line,
and, with its extras, runs a wind-only OpenFOAM case and a short coupled LAMMPS run."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from conftest import lammps_available, openfoam_available

ROOT = Path(__file__).resolve().parents[1]


def test_pyproject_lists_every_package_and_template_set():
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(conf["packages"])
    code = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "harness").rglob("__init__.py")
            if "__pycache__" not in p.parts}
    assert code <= listed, f"packages missing from pyproject.toml: {sorted(code - listed)}"
    data = {name: Path(d) for name, d in conf["package-dir"].items()}
    assert data == {"harness.foam_case": Path("foam_case"), "harness.dem_inputs": Path("dem_inputs")}
    for sub in (ROOT / "foam_case").iterdir():
        if sub.is_dir() and sub.name.isidentifier():
            assert f"harness.foam_case.{sub.name}" in listed, sub


def _run(cmd, cwd, env=None, timeout=900):
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
@pytest.mark.openfoam
@pytest.mark.lammps
def test_wheel_installs_and_runs_outside_the_checkout(tmp_path):
    if not openfoam_available():
        pytest.skip("OpenFOAM (simpleFoam) is not installed")
    if not lammps_available():
        pytest.skip("the lammps module is not installed")
    wheels = tmp_path / "wheels"
    r = _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(ROOT), "-w", str(wheels)],
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    wheel = next(wheels.glob("sandflow-*.whl"))
    # the licence travels with the wheel: its SPDX name in the metadata, its text in dist-info
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        meta = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
        licence = [n for n in names if n.endswith("/LICENSE")]
        assert "License-Expression: MIT" in meta.splitlines(), meta[:2000]
        assert licence and z.read(licence[0]) == (ROOT / "LICENSE").read_bytes(), names
    venv = tmp_path / "venv"
    base = getattr(sys, "_base_executable", sys.executable)
    assert _run([base, "-m", "venv", str(venv)], cwd=tmp_path).returncode == 0
    py, exe = venv / "bin" / "python", venv / "bin" / "sandflow"
    r = _run([str(py), "-m", "pip", "install", "-q", str(wheel)], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}

    # the installed package is the wheel's, not the checkout's
    r = _run([str(py), "-c", "import harness, harness.templates as t; "
              "print(harness.__file__); print(t.template_dir('foam_case'))"], cwd=elsewhere, env=env)
    assert r.returncode == 0, r.stderr
    for line in r.stdout.split():
        assert str(venv) in line and str(ROOT) not in line, r.stdout
    # the saturated start of quick ships with the wheel, and a run of quick finds it
    r = _run([str(py), "-c", "from harness.coupling import saturated as s; "
              "from harness.scene import load; import os; "
              "os.environ['SANDFLOW_STATE_CACHE'] = os.path.abspath('nocache'); "
              "e = s.lookup(load('quick')); print(e, e.parent == s.SHIPPED)"],
             cwd=elsewhere, env=env)
    assert r.returncode == 0 and r.stdout.split()[-1] == "True", r.stdout + r.stderr

    # native only: the default runs, the optional backends are refused with the extra to install
    r = _run([str(exe), "run", "quick", "--set", "bed.grains=0", "--out", "native_wind", "--quiet"],
             cwd=elsewhere, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert json.loads((elsewhere / "native_wind" / "summary.json").read_text())["backends"] == {
        "fluid": "native", "dem": "native"}
    for flag, extra in (("--fluid=openfoam", "sandflow[openfoam]"), ("--dem=lammps", "sandflow[lammps]")):
        r = _run([str(exe), "run", "quick", flag, "--out", str(elsewhere / "refused")], cwd=elsewhere, env=env)
        assert r.returncode == 2, (flag, r.returncode, r.stderr[-2000:])
        assert extra in r.stderr, r.stderr[-2000:]

    r = _run([str(py), "-m", "pip", "install", "-q", f"{wheel}[openfoam,lammps]"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]

    # a wind-only OpenFOAM case, from the templates inside the wheel
    r = _run([str(exe), "run", "paper", "--set", "bed.grains=0", "--fluid", "openfoam",
              "--out", "wind_only", "--quiet"], cwd=elsewhere, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((elsewhere / "wind_only" / "summary.json").read_text())
    assert summary["backends"]["fluid"] == "openfoam"
    assert abs(summary["u_star_m_per_s"] - 0.6) < 0.01 * 0.6
    assert summary["versions"]["openfoam"].startswith("v"), summary["versions"]

    # a short coupled LAMMPS run, from the input template inside the wheel
    r = _run([str(exe), "run", "quick", "--dem", "lammps", "--set", "coupling.mode=alternating",
              "--set", "coupling.max_iterations=1",
              "--set", "dem.settle_time=0.02", "--set", "dem.max_time=0.01", "--out", "lammps_short",
              "--quiet"], cwd=elsewhere, env=env)
    assert r.returncode == 4, r.stderr[-3000:]   # one iteration: a run without a result
    summary = json.loads((elsewhere / "lammps_short" / "summary.json").read_text())
    assert summary["converged"] is False
    assert summary["backends"]["dem"] == "lammps" and summary["coupling_iterations"] == 1
