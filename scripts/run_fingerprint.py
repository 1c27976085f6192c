"""Fingerprints of a run's results, to show that a refactoring changed no number.

    python scripts/run_fingerprint.py RUN_DIR [RUN_DIR ...]

Prints, per run directory, the sha256 of summary.json, wind_profile.csv, grain_profile.csv
and history.csv with what legitimately differs between two runs of the same scene left
out: wall and CPU times, per-segment timings, package versions and the threads the native
DEM was given (none of which changes a result). Two runs of the same scene with the native
backends (deterministic) must print the same hashes.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import sys
from pathlib import Path

#: summary keys, at any depth, that are not results
NOT_RESULTS = {"wall_time_s", "cpu_time_s", "segments", "versions", "native_dem_threads",
               "profile", "progress_log", "cost_per_answer_cpu_s"}   # (CPU x error^2)
HISTORY_NOT_RESULTS = {"wall_time_s", "cpu_time_s"}


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items()
                if k not in NOT_RESULTS and not k.endswith("_wall_s")}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def fingerprint(run: Path) -> dict:
    out = {}
    summary = json.loads((run / "summary.json").read_text())
    out["summary.json"] = _sha(json.dumps(_strip(summary), sort_keys=True).encode())
    for name in ("wind_profile.csv", "grain_profile.csv"):
        p = run / name
        out[name] = _sha(p.read_bytes()) if p.is_file() else None
    p = run / "history.csv"
    if p.is_file():
        rows = list(csv.DictReader(io.StringIO(p.read_text())))
        kept = [{k: v for k, v in r.items() if k not in HISTORY_NOT_RESULTS} for r in rows]
        out["history.csv"] = _sha(json.dumps(kept, sort_keys=True).encode())
    return out


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    for arg in argv:
        print(json.dumps({"run": arg, **fingerprint(Path(arg))}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
