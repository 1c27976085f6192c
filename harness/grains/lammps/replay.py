"""Rerun one LAMMPS stage of a run from its own directory (library mode, issue 38 item 1).

In library mode the wind reaches LAMMPS through ``fix external`` and sandflow's Python
callback, so ``lmp -in input.lammps`` alone stops with "Fix external callback function not
set". Each stage directory of such a run (``stages/iter_NN/dem/``) therefore keeps what its
LAMMPS stage ran from and under:

- ``start.restart``: the LAMMPS restart of the grains when the stage began (contact
  histories included; the stage itself began from it: the session wrote it, which sets
  LAMMPS up again exactly as reading it does);
- ``start_state.npz`` and ``final_state.npz``: the grains at the start and at the end
  (x, y, vx, vy, omega, diameter per grain id; SI units);
- ``replay.json``: the frozen wind U per fluid cell (m/s) and the LAMMPS runs in order
  (steps, sample interval);
- ``replay.py``: ``python replay.py`` starts a fresh LAMMPS (the ``lammps`` module, one
  rank) from ``start.restart`` with the same input, the same drag callback and the same
  runs, writes ``replay/final_state.npz`` and compares it with ``final_state.npz``: it
  prints "identical" and exits 0, or prints the largest differences and exits 1.

The replay is bit for bit (tested): LAMMPS starts the same way from the restart in a fresh
process, and the drag is sandflow's own function, imported from the installed package.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from .. import state_io
from ..base import GrainState

REPLAY_JSON = "replay.json"
START_RESTART = "start.restart"
START_STATE = "start_state.npz"
FINAL_STATE = "final_state.npz"
SCRIPT = "replay.py"
FIELDS = ("x_m", "y_m", "vx_m_per_s", "vy_m_per_s", "omega_rad_per_s", "diameter_m")

SCRIPT_TEXT = '''"""Rerun this LAMMPS stage: python replay.py (see harness/grains/lammps/replay.py).

A fresh LAMMPS from start.restart, the wind of replay.json through the same callback, the
same runs; the result goes to replay/ and is compared with final_state.npz."""
import sys
from pathlib import Path

from harness.grains.lammps.replay import main

sys.exit(main(Path(__file__).resolve().parent))
'''


def save_state(path: Path, st: GrainState) -> None:
    """The grains as the saved-state file of grains.state_io (arrays, digest, atomic)."""
    state_io.save_state(path, st)


def load_state(path: Path) -> GrainState:
    return state_io.load_state(path)[0]


class Recorder:
    """What a library stage records for its replay: the runs it made, in order."""

    def __init__(self, stage_dir: Path, wind_U_m_per_s, start: GrainState):
        self.dir = Path(stage_dir)
        self.runs: list[list[int]] = []
        self.wind = None if wind_U_m_per_s is None else [float(u) for u in wind_U_m_per_s]
        save_state(self.dir / START_STATE, start)

    def run(self, steps: int, sample_every: int) -> None:
        self.runs.append([int(steps), int(sample_every)])

    def finish(self, final: GrainState) -> None:
        from ...output.rundir import atomic_write_json, atomic_write_text
        save_state(self.dir / FINAL_STATE, final)
        atomic_write_json(self.dir / REPLAY_JSON, {
            "what": "the LAMMPS runs of this stage and its frozen wind; python replay.py "
                    "reruns them from start.restart (harness/grains/lammps/replay.py)",
            "wind_U_m_per_s": self.wind, "runs": self.runs})
        atomic_write_text(self.dir / SCRIPT, SCRIPT_TEXT)


def replay(stage_dir: Path, out: Path | None = None) -> GrainState:
    """Rerun the stage in ``stage_dir`` (stages/iter_NN/dem of a library-mode run) in this
    process; returns the final state (also written to out/final_state.npz, default
    stage_dir/replay)."""
    from ...errors import SceneError
    from ...scene import load
    from ...wind.grid import column
    from .session import LibrarySession
    stage_dir = Path(stage_dir)
    run_dir = stage_dir.parents[2]
    missing = [n for n in (REPLAY_JSON, START_RESTART, START_STATE)
               if not (stage_dir / n).is_file()]
    if missing:
        raise SceneError(f"{stage_dir}: no LAMMPS stage to replay here (missing "
                         f"{', '.join(missing)}: a library-mode stage of sandflow 2026-12-22 "
                         "or later keeps them)", "stage_dir", str(stage_dir))
    rec = json.loads((stage_dir / REPLAY_JSON).read_text())
    scene = load(str(run_dir / "scene.toml"))
    col = column(scene)
    out = Path(out) if out is not None else stage_dir / "replay"
    out.mkdir(parents=True, exist_ok=True)
    start = load_state(stage_dir / START_STATE)
    s = LibrarySession(scene, col, out, start, rec["wind_U_m_per_s"],
                       restart=(stage_dir / START_RESTART).read_bytes())
    try:
        for steps, every in rec["runs"]:
            s.run(steps, sample_every=every)
        final = s.state
    finally:
        s.close()
    save_state(out / FINAL_STATE, final)
    return final


def differences(a: GrainState, b: GrainState) -> dict:
    """Largest |a - b| per field (SI units); empty if the two are identical."""
    if a.n != b.n:
        return {"grains": abs(a.n - b.n)}
    out = {}
    for f in FIELDS:
        x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
        if not np.array_equal(x, y):
            out[f] = float(np.max(np.abs(x - y)))
    if a.step != b.step:
        out["step"] = abs(a.step - b.step)
    return out


def main(stage_dir: Path) -> int:
    final = replay(stage_dir)
    diff = differences(final, load_state(Path(stage_dir) / FINAL_STATE))
    if not diff:
        print(f"identical: the replay ends where the stage did ({final.n} grains, step "
              f"{final.step}); see {Path(stage_dir) / 'replay'}")
        return 0
    print("the replay differs from the stage: " + ", ".join(
        f"{k} by up to {v:.3g}" for k, v in diff.items()), file=sys.stderr)
    return 1
