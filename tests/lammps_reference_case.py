"""The case behind tests/data/lammps_reference/ (shared by the test and its regeneration).

Regenerate after an intended change of the template or the writer:
    .venv/bin/python tests/lammps_reference_case.py
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reference import REFERENCE_SCENE
from harness.grains.lammps.writer import RunSpec, input_text
from harness.scene import load
from harness.wind.grid import column

REFERENCE = Path(__file__).parent / "data" / "lammps_reference" / "quick_standalone.lammps"
RUN = RunSpec(standalone=True, from_restart=True, drag=True, start_step=1000, steps=5000,
              sample_every=20, thermo_every=100000)


def case_text() -> str:
    scene = load(REFERENCE_SCENE)
    col = column(scene)
    # a sheared profile built from exactly representable arithmetic (no libm calls)
    y = col.centers_m
    U = np.where(y > 0.0, 8.0 * y / (y + 0.01), 0.0)
    return input_text(scene, col, U, RUN)


if __name__ == "__main__":
    REFERENCE.write_text(case_text())
    print(f"wrote {REFERENCE}")
