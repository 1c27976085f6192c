"""Carry a flux-law walk's finished points from one machine to another, small enough to keep.

    .venv/bin/python scripts/walk_archive.py pack FLUXLAW_DIR ARCHIVE_DIR [--stopped]
    .venv/bin/python scripts/walk_archive.py unpack ARCHIVE_DIR FLUXLAW_DIR

A walk (`sandflow fluxlaw`) takes tens of CPU-hours; a machine whose disk is not kept
between jobs loses every finished point with it. ``pack`` writes one
ARCHIVE_DIR/points/seed_S/NAME.tar.xz per finished point (ok or died out; never
rewritten once there, so a version-controlled archive grows by the new points only)
holding what the walk and its report need of it: summary.json, scene.toml,
grain_profile.csv, wind_profile.csv, history.csv, stages/start.json (its start, the
``from`` path made relative to the walk) and state/ (the final state the next point
starts from). About 100-150 kB a point on `quick`'s slab.

With ``--stopped``, a point stopped midway (its job ended with the machine's time: a
checkpoint and no finished summary) goes too, whole but for vtk/ and figures/ to ARCHIVE_DIR/stopped/seed_S/
NAME.tar.xz, about 1-2 MB on a slab 4 times `quick`'s; a later pack replaces it, and
removes it once the point has finished and is packed (its vtk/ series, left out, then
holds the frames after the resume only). Stop the walk first (SIGTERM: each running
point keeps its last checkpoint and writes a failed summary; a point with no summary
was killed, or is still running, and pack warns of it): a running point's checkpoint is
rewritten after every block and could be packed half old, half new.

``unpack`` extracts them under FLUXLAW_DIR/points/ and makes each ``from`` absolute again
there; a stopped point only where the point has no checkpoint of its own. Then the same
``sandflow fluxlaw SCENE --out FLUXLAW_DIR ...`` command continues the walk after its
finished points, resuming the stopped ones from their checkpoints (--resume's bit-for-bit
continuation), and ``--report`` draws the table and chart of the finished ones.
"""
from __future__ import annotations

import argparse
import io
import json
import sys
import tarfile
from pathlib import Path

from harness.coupling.coupler import CHECKPOINT_STEM
from harness.coupling.start import META_FILE, START_COPY_DIR, START_RECORD, STATE_DIR
from harness.runner import failed

FILES = ("summary.json", "scene.toml", "grain_profile.csv", "wind_profile.csv",
         "history.csv")
START = START_RECORD
START_META = f"{START_COPY_DIR}/{META_FILE}"   # its "copied_from": where the start was read
STATE = STATE_DIR
STOPPED = "stopped"                     # ARCHIVE/stopped/: points stopped midway
LEFT_OUT = ("vtk", "figures")           # of a stopped point: rewritten when it finishes


def _finished(point: Path) -> bool:
    try:
        s = json.loads((point / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    return not failed(s)


def _checkpointed(point: Path) -> bool:
    """A point some run of which wrote a checkpoint (its stages' checkpoint.npz)."""
    return any(point.glob(f"stages/*/{CHECKPOINT_STEM}.npz"))


def _add_json(tar: tarfile.TarFile, arcname: str, doc: dict) -> None:
    data = json.dumps(doc, indent=2).encode()
    info = tarfile.TarInfo(arcname)
    info.size = len(data)
    tar.addfile(info, io.BytesIO(data))


class PackError(Exception):
    """A point that cannot be carried as it is (exit 2, nothing half written)."""


def _relative(path: str, walk: Path, point: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(walk.resolve()))
    except ValueError:
        raise PackError(f"{point}: it started from {path}, outside the walk {walk} (moved "
                        "since it ran?), so the link cannot be carried; pack the walk where "
                        "it ran") from None


def _add_start(tar: tarfile.TarFile, point: Path, walk: Path, with_meta: bool) -> None:
    """The start record (and, ``with_meta``, the start copy's meta, as a stopped point
    carries its copy) with their paths relative to ``walk``."""
    start = json.loads((point / START).read_text())
    if start.get("from") is not None:
        start["from"] = _relative(start["from"], walk, point)
    _add_json(tar, START, start)
    if with_meta and (point / START_META).is_file():
        meta = json.loads((point / START_META).read_text())
        if meta.get("copied_from"):
            meta["copied_from"] = _relative(meta["copied_from"], walk, point)
        _add_json(tar, START_META, meta)


def _write(dest: Path, fill) -> None:
    """The archive ``dest`` written whole or not at all (``fill(tar)`` adds its members)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_suffix(".part")
    try:
        with tarfile.open(tmp, "w:xz") as tar:
            fill(tar)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(dest)


def pack(walk: Path, archive: Path, stopped_too: bool = False) -> list[str]:
    """Archive every finished point of ``walk`` not yet in ``archive`` and, with
    ``stopped_too``, every point stopped midway (replacing its older archive); their names,
    a stopped one's with " (stopped)"."""
    done = []
    for point in sorted(walk.glob("points/seed_*/*")):
        if not point.is_dir():
            continue
        rel = point.relative_to(walk)
        dest = archive / rel.parent / f"{rel.name}.tar.xz"
        stopped = archive / STOPPED / rel.relative_to("points").parent / f"{rel.name}.tar.xz"
        if _finished(point):
            if not dest.exists():
                def fill(tar, point=point):
                    for name in FILES:
                        if (point / name).is_file():
                            tar.add(point / name, arcname=name)
                    _add_start(tar, point, walk, with_meta=False)
                    if (point / STATE).is_dir():
                        tar.add(point / STATE, arcname=STATE)
                _write(dest, fill)
                done.append(str(rel))
            stopped.unlink(missing_ok=True)
        elif stopped_too and _checkpointed(point) and (point / START).is_file():
            if not (point / "summary.json").is_file():
                print(f"walk_archive: warning: {rel} has no summary (killed, or still "
                      "running? a running point's checkpoint may be packed half old, half "
                      "new: stop the walk first)", file=sys.stderr)

            def fill(tar, point=point):
                for f in sorted(point.rglob("*")):
                    r = f.relative_to(point)
                    if (f.is_file() and r.parts[0] not in LEFT_OUT
                            and str(r) not in (START, START_META)):
                        tar.add(f, arcname=str(r))
                _add_start(tar, point, walk, with_meta=True)
            _write(stopped, fill)
            done.append(f"{rel} (stopped)")
    return done


def unpack(archive: Path, walk: Path) -> list[str]:
    """Extract every archived point into ``walk``, but not over a point finished there
    nor a stopped one over a point with a checkpoint of its own; their names."""
    done = []
    finished = sorted(archive.glob("points/seed_*/*.tar.xz"))
    for tarpath in finished + sorted(archive.glob(f"{STOPPED}/seed_*/*.tar.xz")):
        rel = tarpath.relative_to(archive)
        is_stopped = rel.parts[0] == STOPPED
        point = walk / "points" / rel.relative_to(rel.parts[0]).parent / rel.name[
            :-len(".tar.xz")]
        if _finished(point) or (is_stopped and _checkpointed(point)):
            continue
        point.mkdir(parents=True, exist_ok=True)
        with tarfile.open(tarpath, "r:xz") as tar:
            tar.extractall(point, filter="data")
        for name, key in ((START, "from"), (START_META, "copied_from")):
            if not (point / name).is_file():
                continue
            doc = json.loads((point / name).read_text())
            if doc.get(key):
                doc[key] = str((walk / doc[key]).resolve())
                (point / name).write_text(json.dumps(doc, indent=2))
        done.append(str(point.relative_to(walk)) + (" (stopped)" if is_stopped else ""))
    return done


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("pack", "unpack"))
    ap.add_argument("source", type=Path)
    ap.add_argument("dest", type=Path)
    ap.add_argument("--stopped", action="store_true",
                    help="pack: the points stopped midway too, with their checkpoints "
                         "(stop the walk first)")
    a = ap.parse_args()
    if not a.source.is_dir():
        print(f"walk_archive: {a.source}: not a directory", file=sys.stderr)
        return 2
    try:
        names = (pack(a.source, a.dest, a.stopped) if a.action == "pack"
                 else unpack(a.source, a.dest))
    except PackError as exc:
        print(f"walk_archive: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"action": a.action, "points": names}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
