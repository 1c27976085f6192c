"""Compare the OpenFOAM and native wind columns on one scene (wind only, then with a
dense-bed drag profile or with sources saved by a coupled run).

    .venv/bin/python scripts/compare_openfoam_native.py [scene] [--sources run_dir/sources.npz]

Prints max |dU|/U, relative dU per height in the air, the Reynolds-stress difference in
units of u*^2, both recovered u* and both momentum residuals. Issue 6's targets: wind only
0.5% in U and u*; with the sources of a converged quick run 1% in U, 5% u*^2 in stress.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from harness.scene import load
from harness.wind.base import GrainSources
from harness.wind.native import NativeWind
from harness.wind.openfoam import OpenFOAMWind


def dense_bed_sources(col, nu_t=None):
    y = col.centers_m
    beta = np.where(y < 0, 5000.0, 100.0 * np.exp(-y / 0.005))
    u_p = np.where(y < 0, 0.0, 2.0 * (1 - np.exp(-y / 0.003)))
    conc = np.where(y < 0, 0.5, 0.005 * np.exp(-y / 0.004))
    return GrainSources(beta, u_p, conc, nu_t_frozen_m2_per_s=nu_t)


def compare(label, scene, po, pn):
    u2 = scene.wind.u_star ** 2
    air = po.column.centers_m > 0
    rel = np.abs(po.U_m_per_s / pn.U_m_per_s - 1)[air]
    print(f"{label}: max|dU|/Umax {np.max(np.abs(po.U_m_per_s - pn.U_m_per_s)) / pn.U_m_per_s.max():.2e}"
          f"  max rel dU (air) {rel.max():.2e}"
          f"  max dRey/u*^2 {np.max(np.abs(po.reynolds_stress_m2_per_s2 - pn.reynolds_stress_m2_per_s2)) / u2:.2e}"
          f"  u* openfoam {po.u_star_recovered_m_per_s:.5f} native {pn.u_star_recovered_m_per_s:.5f}"
          f"  momentum residual {po.momentum_residual:.1e} / {pn.momentum_residual:.1e}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("scene", nargs="?", default="quick")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--sources", help="npz with beta_per_s, u_p_m_per_s, concentration "
                    "[, nu_t_frozen_m2_per_s, k_frozen_m2_per_s2], or a coupled run's "
                    "stages/iter_NN/wind/sources.npz")
    args = ap.parse_args(argv)
    scene = load(args.scene, args.set)
    work = Path(tempfile.mkdtemp(prefix="sandflow-compare-"))
    of, nat = OpenFOAMWind(scene), NativeWind(scene)
    t = time.time()
    p0 = of.solve(None, workdir=work / "w0")
    print(f"openfoam wind only {time.time() - t:.2f} s, case {work / 'w0'}")
    compare("wind only", scene, p0, nat.solve(None))
    if args.sources:
        d = dict(np.load(args.sources))
        # a coupled run's stages/iter_NN/wind/sources.npz prefixes the applied ones
        pre = "applied_" if "applied_beta_per_s" in d else ""
        get = lambda k: d.get(pre + k)
        src = GrainSources(get("beta_per_s"), get("u_p_m_per_s"), get("concentration"),
                           get("nu_t_frozen_m2_per_s") if get("nu_t_frozen_m2_per_s")
                           is not None else p0.nu_t_m2_per_s, get("k_frozen_m2_per_s2"))
    else:
        src = dense_bed_sources(of.column, p0.nu_t_m2_per_s)
    po = of.solve(src, initial=p0, workdir=work / "w1")
    compare("with sources", scene, po, nat.solve(src, initial=p0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
