"""Carry a flux-law walk's finished points from one machine to another, small enough to keep.

    .venv/bin/python scripts/walk_archive.py pack FLUXLAW_DIR ARCHIVE_DIR
    .venv/bin/python scripts/walk_archive.py unpack ARCHIVE_DIR FLUXLAW_DIR

A walk (`sandflow fluxlaw`) takes tens of CPU-hours; a machine whose disk is not kept
between jobs loses every finished point with it. ``pack`` writes one
ARCHIVE_DIR/points/seed_S/NAME.tar.xz per finished point (ok or died out; never
rewritten once there, so a version-controlled archive grows by the new points only)
holding what the walk and its report need of it: summary.json, scene.toml,
grain_profile.csv, wind_profile.csv, history.csv, stages/start.json (its start, the
``from`` path made relative to the walk) and state/ (the final state the next point
starts from). About 100-150 kB a point on `quick`'s slab. Points stopped midway are not
packed (their checkpoints are the machine's); a rerun starts them again.

``unpack`` extracts them under FLUXLAW_DIR/points/ and makes each ``from`` absolute again
there. Then the same ``sandflow fluxlaw SCENE --out FLUXLAW_DIR ...`` command continues
the walk after its finished points, and ``--report`` draws the table and chart of them.
"""
from __future__ import annotations

import argparse
import io
import json
import sys
import tarfile
from pathlib import Path

from harness.runner import failed

FILES = ("summary.json", "scene.toml", "grain_profile.csv", "wind_profile.csv",
         "history.csv")
START = "stages/start.json"
STATE = "state"


def _finished(point: Path) -> bool:
    try:
        s = json.loads((point / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    return not failed(s)


def pack(walk: Path, archive: Path) -> list[str]:
    """Archive every finished point of ``walk`` not yet in ``archive``; their names."""
    done = []
    for point in sorted(walk.glob("points/seed_*/*")):
        if not point.is_dir() or not _finished(point):
            continue
        rel = point.relative_to(walk)
        dest = archive / rel.parent / f"{rel.name}.tar.xz"
        if dest.exists():
            continue
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_suffix(".part")
        with tarfile.open(tmp, "w:xz") as tar:
            for name in FILES:
                if (point / name).is_file():
                    tar.add(point / name, arcname=name)
            start = json.loads((point / START).read_text())
            if start.get("from") is not None:
                start["from"] = str(Path(start["from"]).resolve().relative_to(walk.resolve()))
            data = json.dumps(start, indent=2).encode()
            info = tarfile.TarInfo(START)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
            if (point / STATE).is_dir():
                tar.add(point / STATE, arcname=STATE)
        tmp.rename(dest)
        done.append(str(rel))
    return done


def unpack(archive: Path, walk: Path) -> list[str]:
    """Extract every archived point into ``walk`` (an existing point directory is left
    alone); their names."""
    done = []
    for tarpath in sorted(archive.glob("points/seed_*/*.tar.xz")):
        rel = tarpath.relative_to(archive)
        point = walk / rel.parent / rel.name[:-len(".tar.xz")]
        if (point / "summary.json").exists():
            continue
        point.mkdir(parents=True, exist_ok=True)
        with tarfile.open(tarpath, "r:xz") as tar:
            tar.extractall(point, filter="data")
        start = json.loads((point / START).read_text())
        if start.get("from") is not None:
            start["from"] = str((walk / start["from"]).resolve())
            (point / START).write_text(json.dumps(start, indent=2))
        done.append(str(point.relative_to(walk)))
    return done


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("pack", "unpack"))
    ap.add_argument("source", type=Path)
    ap.add_argument("dest", type=Path)
    a = ap.parse_args()
    if not a.source.is_dir():
        print(f"walk_archive: {a.source}: not a directory", file=sys.stderr)
        return 2
    names = (pack if a.action == "pack" else unpack)(a.source, a.dest)
    print(json.dumps({"action": a.action, "points": names}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
