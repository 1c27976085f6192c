"""Make the saturated state a built-in scene ships with (harness/scene/states/KEY/).

    .venv/bin/python scripts/make_saturated.py quick [--out runs/saturated_quick] [--set ...]

Runs the scene from rest (saturated starts off, so no earlier state is reused) with its
own defaults and copies, and, if it converges, copies its final state into the package's
states folder under the scene's key (harness/coupling/saturated.py), with entry.json
saying where it came from. A fresh clone's first ``sandflow run quick`` then starts from it
and discards coupling.saturated_spin_up instead of spinning up from rest. Rerun it when a
default that changes the key (grains, slab, bed, sand, air, domain, u*, fluid column)
changes: tests/test_copies.py checks that every built-in scene's key has its state.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene")
    ap.add_argument("--out", default=None)
    ap.add_argument("--set", dest="sets", action="append", default=[])
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from harness.coupling import saturated
    from harness.scene import load
    out = Path(args.out or ROOT / "runs" / f"saturated_{args.scene}")
    cmd = [sys.executable, "-m", "harness", "run", args.scene, "--out", str(out), "--force",
           "--set", "coupling.saturated_start=false"]
    for s in args.sets:
        cmd += ["--set", s]
    env = {**os.environ, "SANDFLOW_STATE_CACHE": "off"}
    if subprocess.run(cmd, cwd=ROOT, env=env).returncode not in (0, 4):   # 4: see below
        return 3
    summary = json.loads((out / "summary.json").read_text())
    if not summary.get("converged"):
        print(f"make_saturated: the run did not converge ({summary.get('reason')})",
              file=sys.stderr)
        return 3
    scene = load(args.scene, list(args.sets))
    key = saturated.key(scene)
    entry = saturated.SHIPPED / key
    shutil.rmtree(entry, ignore_errors=True)
    shutil.copytree(out / "state", entry / "state")
    (entry / saturated.ENTRY_FILE).write_text(json.dumps({
        "key": key, "scene": args.scene, "sets": args.sets,
        "fields": saturated.key_values(scene),
        "source": f"scripts/make_saturated.py {args.scene}",
        "flux_kg_per_m_s": summary.get("flux_kg_per_m_s"),
        "flux_std_error_kg_per_m_s": summary.get("flux_std_error_kg_per_m_s"),
        "reason": summary.get("reason"),
        "sandflow": summary.get("versions", {}).get("sandflow")}, indent=1) + "\n")
    print(json.dumps({"entry": str(entry.relative_to(ROOT)), "key": key,
                      "flux_kg_per_m_s": summary.get("flux_kg_per_m_s")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
