"""Each run directory's README.txt: what every file in it is.

The table is kept here, in the package, so an installed sandflow writes it into every run
directory; docs/rundir.md shows the same table between its markers (tests/test_readme.py
checks they agree; regenerate that part of the page: ``python -m harness.output.readme``).
"""
from __future__ import annotations

import re
import textwrap

#: (file, what) in markdown, as docs/rundir.md shows them
FILES: tuple[tuple[str, str], ...] = (
    ('`README.txt`',
     'this table, as plain text, written into every run directory'),
    ('`scene.toml`',
     'the resolved scene, every default filled in; `sandflow run DIR/scene.toml` '
     'reproduces the run'),
    ('`check.json`',
     'the derived quantities of `sandflow check`'),
    ('`summary.json`',
     '`converged` and `reason`, `coupling_iterations`, `flux_kg_per_m_s` (counted '
     'from the grains, per unit width), `u_star_m_per_s` (recovered from the '
     "linear part of the Reynolds stress; the window's mean u* where that fit fails, "
     '`u_star_source` says which), `kawamura_flux_kg_per_m_s` at that u*, '
     '`threshold_u_star_m_per_s`, `classic_fluxes_kg_per_m_s` (Kawamura, Owen, '
     'Bagnold, Lettau at that u*), `kawamura_budget` (the Kawamura ratio as stress '
     'share x transport efficiency, [figures.md](figures.md)), `wall_time_s`, '
     '`cpu_time_s`, `cost_per_answer_cpu_s` (the CPU seconds a flux at 10 % '
     "relative standard error costs at this run's rate: `cpu_time_s` x (relative "
     'error / 0.10)^2, [tradeoff.md](tradeoff.md)), `profile_batches` (the '
     "batches behind the profiles' bands), `backends`, `versions`"),
    ('`wind_profile.csv`',
     'one row per fluid cell: `y_m`, `y_over_d` (from the initial bed surface), '
     '`U`, `k`, `epsilon`, `nu_t`, `reynolds_stress`, `viscous_stress`, '
     '`total_stress`, `C`, `beta`, `u_p_drag`, `drag_source`, `k_source`, ...'),
    ('`grain_profile.csv`',
     'one row per DEM height bin: `y_m`, `y_over_d`, `C`, `u_p`, `f_B`, '
     '`collision_rate`, `samples`, `C_eq10`'),
    ('`history.csv`',
     'one row per coupling iteration of the alternating mode, per block '
     '(`dem.check_interval`) of the concurrent mode (flux, recovered u*, wind '
     'change, flux change, wall time)'),
    ('`columns.json`',
     'the unit of every column of every CSV (SI; stresses kinematic, m^2/s^2)'),
    ('`figures/`',
     "the paper's five figures and a convergence figure (PNG), with the data of "
     'each as CSV; each profile with its standard error per bin (`*_std_error`, '
     'batch means over the averaging window, drawn as a band of 2 errors) and the '
     "heights the paper's text names for it (dotted)"),
    ('`stages/iter_NN/{wind,dem}/`',
     'what each coupling stage wrote (OpenFOAM cases, LAMMPS inputs, DEM states); '
     'every directory where an external code ran has `commands.sh`, the exact '
     'command lines with the environment sandflow set, and its logs: each OpenFOAM '
     'case `stages/iter_NN/wind/` (with `case.foam`; `sh commands.sh` replays the '
     'whole solve, dictionary edits included, in a fresh `replay/`, never '
     'overwriting a log; the grains as fields `sandflow_dragCoefficient`, '
     '`sandflow_grainVolumeFraction`, `sandflow_grainVelocity`, '
     '`sandflow_dragForceDensity` in `0/` and the last time directory; its long '
     "logs but the last segment's gzipped, `log.NAME.gz`: [openfoam.md](openfoam.md)); "
     'the standalone LAMMPS '
     'session of the whole run `stages/iter_00/dem/lammps/` (one `lmp` per DEM '
     'check interval, each continuing from the restart the previous one left; '
     "every interval's `input.NNNN.lammps`, `log.NNNN.lammps` and "
     '`stdout.NNNN.lammps` are kept); a library-mode LAMMPS stage keeps '
     '`start.restart`, `start_state.npz`, `final_state.npz`, `replay.json` and '
     '`replay.py` (`python replay.py` reruns it in a fresh LAMMPS, bit for bit: '
     '[lammps.md](lammps.md))'),
    ('`stages/iter_NN/rerun.sh`, `checkpoint.{npz,json,sha256}`, `done.json`',
     'alternating mode: rerun this iteration by hand (`sandflow rerun`); the state '
     '`--resume` and `rerun` continue from, with the digest of both files (written '
     'last); the marker of a finished iteration'),
    ('`stages/concurrent/{dem,wind}/`, `stages/concurrent/checkpoint.{npz,json}`',
     "concurrent mode (`quick`'s default): what the grain and wind backends wrote "
     '(as `iter_NN/` above), and the one rolling checkpoint (grains, wind, window '
     'sums, flux series) rewritten after every block, which `--resume` continues '
     'bit for bit'),
    ('`stages/copies/`',
     'a run on copies (`--copies N`, [coupling.md](coupling.md)): `start/state/` '
     "the saturated state every copy starts from, `copy_K/` each copy's own "
     'rolling checkpoint (`checkpoint.{npz,json}`), `run.log`, `dem/`, `wind/` and '
     '`pid` (the process that holds it), and `pooled.json`, the pooled flux, error '
     "and chi^2 after every round; the run's `history.csv` is copy 0's"),
    ('`.sandflow-run.json`',
     'written first: the marker that this is a sandflow run directory, with the '
     "run's identity (hash of the resolved scene and backends), sandflow's version "
     'and when it was made'),
    ('`.sandflow-lock`',
     'while a process writes the directory: its PID, host and start (removed when '
     'it ends)'),
    ('`stages/segments.json`',
     'wall and CPU time of each process that worked on the run (a resumed run has '
     "several), summed into the summary's `wall_time_s` and `cpu_time_s`"),
    ('`logs/traceback.txt`',
     "a failed run's traceback (the terminal shows one line)"),
    ('`state/`',
     'the final state (`grains.npz`: the DEM state with its contact history; '
     '`wind.npz`: U, k, epsilon, nu_t, the drag sources; `meta.json`: what a scene '
     'must match) that `run --from` starts from'),
    ('`stages/start.json`, `stages/start/`',
     'how the run started (`--from` path, or the seeded start and the launched '
     "grains) and a `--from` run's copy of its start state"),
    ('`stages/backends.json`, `stages/machine.json`',
     'the backends, and the machine profile, launchers and MPI ranks'),
    ('`vtk/`',
     '`wind.pvd`, `grains.pvd`, their `.vtu` files, `wind_result.vtu` and '
     '`units.json`, for ParaView / pyvista'),
    ('`logs/run.log`',
     "the run's own progress lines, as the terminal showed them (written with "
     "`--quiet` too; `--resume` appends). The external codes' logs stay beside "
     "their inputs in `stages/` (each OpenFOAM case's `log.*`, the LAMMPS "
     "session's `log.lammps`)"),
)

BEGIN, END = "<!-- run-files:begin -->", "<!-- run-files:end -->"
README_NAME = "README.txt"


def markdown() -> str:
    """The table as docs/rundir.md shows it."""
    return "\n".join(["| file | what |", "| --- | --- |",
                      *(f"| {a} | {b} |" for a, b in FILES)])


def _plain(md: str) -> str:
    """Markdown to plain text: links to their text with the page named, code marks off."""
    md = re.sub(r"\[([^\]]+)\]\(([^)]+)\)",
                lambda m: m.group(1) if m.group(1) == m.group(2) else
                f"{m.group(1)} (docs/{m.group(2)})" if not m.group(2).startswith("http")
                else f"{m.group(1)} ({m.group(2)})", md)
    return md.replace("`", "")


def text(scene: str, identity: str | None, version: str | None) -> str:
    """README.txt of a run directory of ``scene``."""
    head = (f"A sandflow run directory: scene {scene!r}, sandflow {version or '?'}"
            + (f", run identity {identity[:16]}" if identity else "") + ".\n"
            "What each file is (the same table, with links: docs/rundir.md of sandflow).\n"
            "Units of every CSV column: columns.json. The verdict and the flux: summary.json.\n")
    body = []
    for a, b in FILES:
        body.append(_plain(a))
        body.extend(textwrap.wrap(_plain(b), 88, initial_indent="    ",
                                  subsequent_indent="    ", break_on_hyphens=False))
    return head + "\n" + "\n".join(body) + "\n"


def main() -> int:
    """Rewrite docs/rundir.md's table from FILES (run in a checkout)."""
    from pathlib import Path
    page = Path(__file__).resolve().parents[2] / "docs" / "rundir.md"
    t = page.read_text()
    a, rest = t.split(BEGIN)
    _, b = rest.split(END)
    page.write_text(f"{a}{BEGIN}\n{markdown()}\n{END}{b}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
