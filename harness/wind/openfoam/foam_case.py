"""Pure writer of the OpenFOAM (v1912 simpleFoam, kEpsilon) case of the wind column.

``case_files(scene, column, sources, ...)`` returns ``{relative path: text}``; nothing
here touches the disk or runs OpenFOAM, so the writer is tested against stored
reference cases. Every file comes from one template in ``foam_case/`` (top of the
repository) filled with ``string.Template``; the repeated blocks (one cellZone and its
sources per cell row) come from the small templates in ``foam_case/parts/``. Numbers are
written only through ``_num``, which refuses anything but a finite float.

Physics (per unit mass of air, the same as the native column):
  U:       g_x / (1 - C) + beta (u_p - U)          g_x = u*^2 / h
           = drive g_x (everywhere) + Su_x = g_x (1/(1-C) - 1) + beta u_p (per row,
             vectorSemiImplicitSource) - beta U (per row, DarcyForchheimer, d = beta/nu)
  k:       + G - k_drag_closure beta k             (scalarSemiImplicitSource Su, Sp)
  epsilon: + C1 (1 - C3) G eps/k - C4 k_drag_closure beta eps
  G = ((sigma - rho)/rho) g (nu_t_frozen / Sc) dC/dy (eq. 9, nu_t frozen). A fixed G < 0
  has no positive-k solution where it exceeds the shear production, so it enters
  linearised about the frozen state, G k / k_prev (k: Sp += G / k_prev; epsilon:
  Sp += C1 (1 - C3) G / k_prev, since G eps/k = G_frozen eps / k_prev). At a coupled fixed
  point (k = k_prev) it is the live term. A G > 0 is a constant source (k: Su += G;
  epsilon: Su += C1 (1 - C3) G (eps/k)_frozen). Without a frozen state it is left out.
  Note: v1912's SemiImplicitSource adds fvm::SuSp(Sp) on the right-hand side, so a
  negative Sp (a sink) is applied explicitly (docs/openfoam.md).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from string import Template

import numpy as np

from ...errors import SolverError
from ...physics.constants import GRAVITY_M_PER_S2
from ...scene.model import Scene
from ...templates import read_template
from ..base import GrainSources, WindProfile
from ..grid import Column
from ..profile_tools import buoyancy_gradient

CASE_FILES = (
    "system/controlDict", "system/fvSchemes", "system/fvSolution", "system/blockMeshDict",
    "system/topoSetDict", "system/decomposeParDict",
    "constant/transportProperties", "constant/turbulenceProperties", "constant/fvOptions",
    "0/U", "0/p", "0/k", "0/epsilon", "0/nut",
)
SLICE_WIDTH_M = 0.01          # x and z extent of the one-cell slice (irrelevant in 1-D)
RELAX_U = 0.99                # docs/backends.md: converged in ~1800 iterations for 80 cells
RELAX_TURBULENCE = 0.9
#: floor of the k/epsilon relaxation that keeps an explicit sink stable (solve_plan)
RELAX_TURBULENCE_MIN = 0.01
#: cells with k below this fraction of the column's maximum do not set the relaxation
SIGNIFICANT_K_FRACTION = 1.0e-3
#: OpenFOAM's normalised k/epsilon initial residual at which SIMPLE stops
RESIDUAL_TOLERANCE = 1.0e-7
#: SIMPLE iterations of the first run; the solver continues in segments if needed
FIRST_SEGMENT_ITERATIONS = 1500
#: SIMPLE iterations of each continuation run (at the default relaxation). Odd on
#: purpose: bounded k/epsilon cells can lock the iteration into a period-2 cycle, which
#: segment ends an even number of iterations apart would sample in the same phase and
#: take for a steady state (measured: U moved 2.9e-4 of U_max every iteration while the
#: segment-to-segment change was 2e-11).
CONTINUATION_ITERATIONS = 501
#: k below which the buoyancy linearisation G k / k_prev is not divided by k_prev
K_FLOOR_M2_PER_S2 = 1.0e-10


def _num(x, what: str = "value") -> str:
    """A finite float as OpenFOAM text (shortest round-trip repr)."""
    v = float(x)
    if not math.isfinite(v):
        raise SolverError(f"refusing to write non-finite {what} = {v!r}",
                          solver="openfoam", where="case writer")
    return repr(v)


def _template(rel: str) -> Template:
    return Template(read_template("foam_case", rel))


def _fill(rel: str, **values) -> str:
    return _template(rel).substitute(**values)


@dataclass(frozen=True)
class RowSources:
    """Per-row source coefficients, (N,) arrays in column order, per unit mass of air."""
    drive_x: float             # uniform g_x, m/s^2
    body_x: np.ndarray         # g_x / (1 - C), m/s^2 (the total body force per row)
    Su_x: np.ndarray           # explicit momentum source beyond the uniform drive, m/s^2
    beta_per_s: np.ndarray     # implicit drag coefficient (DarcyForchheimer d = beta/nu), 1/s
    u_p_m_per_s: np.ndarray
    k_Su: np.ndarray           # m^2/s^3
    k_Sp: np.ndarray           # 1/s
    epsilon_Su: np.ndarray     # m^2/s^4
    epsilon_Sp: np.ndarray     # 1/s
    buoyancy_G: np.ndarray     # eq. 9 production with frozen nu_t, m^2/s^3

    @property
    def active(self) -> np.ndarray:
        """Rows that need a cellZone (any non-zero source)."""
        return ((self.Su_x != 0) | (self.beta_per_s != 0) | (self.k_Su != 0)
                | (self.k_Sp != 0) | (self.epsilon_Su != 0) | (self.epsilon_Sp != 0))


def row_sources(scene: Scene, column: Column, sources: GrainSources | None,
                previous: WindProfile | None = None) -> RowSources:
    """The source coefficients of every row. previous supplies eps/k for the epsilon
    buoyancy term (and nu_t if sources carry none); without it that term is left out."""
    n = column.n
    src = sources if sources is not None else GrainSources.none(n)
    beta = np.asarray(src.beta_per_s, float)
    u_p = np.asarray(src.u_p_m_per_s, float)
    conc = np.asarray(src.concentration, float)
    src.check(n, "openfoam", "case writer")
    f = scene.fluid
    gx = scene.wind.u_star ** 2 / scene.domain.height
    body = gx / (1.0 - conc)
    Su_x = (body - gx) + beta * u_p
    nu_t = src.nu_t_frozen_m2_per_s
    if nu_t is None and previous is not None:
        nu_t = previous.nu_t_m2_per_s
    if nu_t is not None and np.any(conc != 0):
        reduced = (scene.sand.density - scene.air.density) / scene.air.density
        G = reduced * GRAVITY_M_PER_S2 * (np.asarray(nu_t, float) / f.schmidt) \
            * buoyancy_gradient(conc, column, f.buoyancy_gradient)
    else:
        G = np.zeros(n)
    k_Su = np.zeros(n)
    k_Sp = -f.k_drag_closure * beta
    eps_Su = np.zeros(n)
    eps_Sp = -f.c4 * f.k_drag_closure * beta
    k_frozen = src.k_frozen_m2_per_s2 if src.nu_t_frozen_m2_per_s is not None else None
    if k_frozen is None and previous is not None:
        k_frozen = previous.k_m2_per_s2
    if k_frozen is not None and np.any(G != 0):
        # G ~ nu_t ~ k: linearised about the frozen state (the sources' own k_frozen, as
        # the native column does, else the previous profile's), G = G_frozen k / k_prev
        # Only a sink (G < 0) is linearised: a positive G/k_prev as Sp is an implicit
        # growth rate, and with k_prev ~ 1e-10 in the bed it reached 5e8 1/s and drove k to
        # 3e11 m^2/s^2 there (measured). A positive G is a constant k source, as in the
        # native column; its epsilon term C1 (1-C3) G eps/k takes eps/k of the frozen state,
        # Cmu k_frozen / nu_t_frozen (native: the live eps/k; both are the same at a
        # coupled fixed point, and G > 0 occurs only inside the bed, where k ~ 0).
        k_prev = np.maximum(np.asarray(k_frozen, float), K_FLOOR_M2_PER_S2)
        sink = G < 0
        k_Sp = k_Sp + np.where(sink, G / k_prev, 0.0)
        k_Su = k_Su + np.where(sink, 0.0, G)
        eps_Sp = eps_Sp + np.where(sink, f.c1 * (1.0 - f.c3) * G / k_prev, 0.0)
        nut_prev = np.maximum(np.asarray(nu_t, float), 1e-300)
        eps_Su = eps_Su + np.where(sink, 0.0,
                                   f.c1 * (1.0 - f.c3) * G * f.c_mu * k_prev / nut_prev)
    return RowSources(drive_x=gx, body_x=body, Su_x=Su_x, beta_per_s=beta, u_p_m_per_s=u_p,
                      k_Su=k_Su, k_Sp=k_Sp, epsilon_Su=eps_Su, epsilon_Sp=eps_Sp,
                      buoyancy_G=G)


@dataclass(frozen=True)
class SolvePlan:
    """How simpleFoam iterates one case: relaxation and iteration budgets."""
    relax_k: float
    relax_epsilon: float
    first_iterations: int         # SIMPLE iterations of the first run
    segment_iterations: int       # of each continuation run
    max_iterations: int           # cap over all runs
    sink_ratio: float             # max S/A of the explicit k sink over the cells (wall excluded)


def solve_plan(scene: Scene, column: Column, rows: RowSources, fields: dict) -> SolvePlan:
    """Relaxation factors that keep the explicit sinks stable, and budgets to match.

    v1912 applies a negative Sp explicitly. With implicit under-relaxation alpha a cell's
    update is k_new = alpha b/A + [(1 - alpha) - alpha S/A] k_old (S the sink rate, A the
    implicit diagonal per unit volume: eps/k plus the two diffusion coefficients), so it
    converges monotonically only for alpha <= 1/(1 + S/A). With the dense bed's k sink
    (S/A ~ 5-50) the default 0.9 left k oscillating between bounded and large values in the
    bed-top cells and the 'converged' state 5.6 % of U_max off the native solution
    (docs/openfoam.md). A is taken from the starting fields, over the cells with a
    significant k (the wall cell, epsilon imposed, excluded); alpha is clipped to
    [RELAX_TURBULENCE_MIN, RELAX_TURBULENCE]. A smaller alpha slows every cell alike, so
    the iteration budgets (fluid.max_iterations is the budget at the default relaxation)
    grow by RELAX_TURBULENCE / alpha (relaxed_plan)."""
    f, nu = scene.fluid, scene.air.kinematic_viscosity
    k = np.maximum(np.asarray(fields["k"], float), 1e-300)
    eps = np.maximum(np.asarray(fields["epsilon"], float), 1e-300)
    nut = np.asarray(fields["nut"], float)
    yc, dy = column.centers_m, column.heights_m

    def diag(sigma):
        cf = (nu + 0.5 * (nut[1:] + nut[:-1]) / sigma) / np.diff(yc)
        return (np.concatenate([[0.0], cf]) + np.concatenate([cf, [0.0]])) / dy

    # cells whose k is negligible (deep in the bed, k ~ 1e-13 or bounded at kMin) carry no
    # stress whatever they do; their S/A (up to ~250 there) would force alpha to its floor
    # and a ~90000-iteration solve for nothing. If they or others do cycle, the solver sees
    # a stalled segment and halves alpha (openfoam.py).
    cells = np.arange(column.n) > 0
    cells &= k > SIGNIFICANT_K_FRACTION * k.max()
    alphas, ratios = [], []
    for sink, implicit in ((-rows.k_Sp, eps / k + diag(f.sigma_k)),
                           (-rows.epsilon_Sp, f.c2 * eps / k + diag(f.sigma_epsilon))):
        ratio = float((np.maximum(sink, 0.0)[cells] / implicit[cells]).max(initial=0.0))
        ratios.append(ratio)
        alphas.append(min(RELAX_TURBULENCE, max(RELAX_TURBULENCE_MIN, 1.0 / (1.0 + ratio))))
    return relaxed_plan(scene, alphas[0], alphas[1], ratios[0])


def relaxed_plan(scene: Scene, relax_k: float, relax_epsilon: float, sink_ratio: float,
                 previous: SolvePlan | None = None) -> SolvePlan:
    """The plan for these relaxation factors: every budget scales with
    RELAX_TURBULENCE / min(alpha); the cap never shrinks below a previous plan's."""
    f = scene.fluid
    slow = RELAX_TURBULENCE / min(relax_k, relax_epsilon)
    cap = int(f.max_iterations * slow)
    return SolvePlan(relax_k=relax_k, relax_epsilon=relax_epsilon,
                     first_iterations=int(min(f.max_iterations, FIRST_SEGMENT_ITERATIONS) * slow),
                     segment_iterations=int(CONTINUATION_ITERATIONS * slow) | 1,
                     max_iterations=cap if previous is None else max(previous.max_iterations,
                                                                      cap),
                     sink_ratio=sink_ratio)


def zone_name(row: int) -> str:
    return f"row{row:04d}"


_INTERNAL_RE = re.compile(r"internalField\s+nonuniform\s+List<(scalar|vector)>\s*(\d+)\s*"
                          r"\(.*?\)\s*;", re.S)


def replace_internal_field(text: str, values: np.ndarray) -> str:
    """An OpenFOAM field file's text with its nonuniform internalField replaced by
    ``values`` (one per cell; for a vector field the x components, y and z set to 0).
    ValueError if the file has no nonuniform list of that length."""
    m = _INTERNAL_RE.search(text)
    if m is None or int(m.group(2)) != len(values):
        raise ValueError(f"no nonuniform internalField of {len(values)} values")
    new = "internalField   " + _internal_field(values, vector=m.group(1) == "vector") + ";"
    return text[:m.start()] + new + text[m.end():]


def _internal_field(values: np.ndarray, vector: bool = False) -> str:
    if vector:
        body = "\n".join(f"({_num(v, 'U')} 0 0)" for v in values)
        return f"nonuniform List<vector>\n{len(values)}\n(\n{body}\n)"
    body = "\n".join(_num(v, "field value") for v in values)
    return f"nonuniform List<scalar>\n{len(values)}\n(\n{body}\n)"


def initial_fields(scene: Scene, column: Column, initial: WindProfile | None) -> dict:
    """U, k, epsilon, nut in column order: the given profile, else a log-law guess."""
    if initial is not None:
        return dict(U=initial.U_m_per_s, k=initial.k_m2_per_s2,
                    epsilon=initial.epsilon_m2_per_s3, nut=initial.nu_t_m2_per_s)
    w, f = scene.wind, scene.fluid
    y0 = w.roughness_length if w.roughness_length else scene.sand.diameter / 30.0
    y = np.maximum(column.centers_m, 0.0)
    h = scene.domain.height
    U = w.u_star / w.von_karman * np.log1p(y / y0)
    k = w.u_star ** 2 / math.sqrt(f.c_mu) * np.maximum(1.0 - y / h, 0.05)
    eps = w.u_star ** 3 / (w.von_karman * (y + max(y0, column.heights_m[0])))
    return dict(U=U, k=k, epsilon=eps, nut=f.c_mu * k ** 2 / eps)


def _block_mesh(column: Column) -> str:
    levels = [column.bottom_m] + ([0.0] if column.bed_cells else []) + [column.top_m]
    w = SLICE_WIDTH_M
    verts, blocks, left, right, empty = [], [], [], [], []
    for y in levels:
        ys = _num(y, "face height")
        verts += [f"    (0 {ys} 0)", f"    ({_num(w)} {ys} 0)", f"    ({_num(w)} {ys} {_num(w)})",
                  f"    (0 {ys} {_num(w)})"]
    n_air = column.n - column.bed_cells
    specs = ([(column.bed_cells, 1.0, "bed, uniform")] if column.bed_cells else []) \
        + [(n_air, column.expansion_ratio, "air, geometric")]
    for j, (cells, grading, _) in enumerate(specs):
        a, b = 4 * j, 4 * (j + 1)
        a0, a1, a2, a3 = a, a + 1, a + 2, a + 3
        b0, b1, b2, b3 = b, b + 1, b + 2, b + 3
        blocks.append(f"    hex ({a0} {a1} {b1} {b0} {a3} {a2} {b2} {b3}) (1 {cells} 1) "
                      f"simpleGrading (1 {_num(grading, 'expansion ratio')} 1)")
        left.append(f"({a0} {b0} {b3} {a3})")
        right.append(f"({a1} {a2} {b2} {b1})")
        empty += [f"({a0} {a1} {b1} {b0})", f"({a3} {b3} {b2} {a2})"]
    top = 4 * (len(levels) - 1)
    summary = "; ".join(f"{c} cells {what}" for c, _, what in specs)
    return _fill("system/blockMeshDict", n_cells=column.n, block_summary=summary,
                 vertices="\n".join(verts), blocks="\n".join(blocks),
                 floor_face="(0 1 2 3)", top_face=f"({top} {top + 1} {top + 2} {top + 3})",
                 left_faces=" ".join(left), right_faces=" ".join(right),
                 empty_faces=" ".join(empty))


def case_files(scene: Scene, column: Column, sources: GrainSources | None, *,
               initial: WindProfile | None = None, previous: WindProfile | None = None,
               nprocs: int = 1) -> dict[str, str]:
    """Every file of the case, {path relative to the case dir: text}.

    initial: starting fields (default: a log-law guess); previous: the profile whose
    eps/k (and nu_t, if sources carry none) freeze the buoyancy terms."""
    f = scene.fluid
    rows = row_sources(scene, column, sources, previous)
    active = np.flatnonzero(rows.active)
    actions, row_text = [], []
    for i in active:
        zone = zone_name(int(i))
        common = dict(row=int(i), zone=zone, y_min=_num(column.faces_m[i], "face height"),
                      y_max=_num(column.faces_m[i + 1], "face height"))
        actions.append(_template("parts/zone_action").substitute(
            common, x_min="-1", z_min="-1", x_max=_num(SLICE_WIDTH_M + 1.0),
            z_max=_num(SLICE_WIDTH_M + 1.0)))
        if rows.Su_x[i] != 0:
            row_text.append(_template("parts/row_momentum").substitute(
                common, Su_x=_num(rows.Su_x[i], "Su_x")))
        if rows.beta_per_s[i] != 0:
            row_text.append(_template("parts/row_drag").substitute(
                common, d=_num(rows.beta_per_s[i] / scene.air.kinematic_viscosity, "d")))
        if rows.k_Su[i] or rows.k_Sp[i] or rows.epsilon_Su[i] or rows.epsilon_Sp[i]:
            row_text.append(_template("parts/row_turbulence").substitute(
                common, k_Su=_num(rows.k_Su[i]), k_Sp=_num(rows.k_Sp[i]),
                epsilon_Su=_num(rows.epsilon_Su[i]), epsilon_Sp=_num(rows.epsilon_Sp[i])))
    fields = initial_fields(scene, column, initial)
    plan = solve_plan(scene, column, rows, fields)
    k_wall = _num(max(float(fields["k"][0]), 1e-12))
    eps_wall = _num(max(float(fields["epsilon"][0]), 1e-12))
    out = {
        "system/controlDict": _fill("system/controlDict",
                                    end_iterations=plan.first_iterations),
        "system/fvSchemes": _fill("system/fvSchemes"),
        "system/fvSolution": _fill("system/fvSolution",
                                   residual_tolerance=_num(RESIDUAL_TOLERANCE),
                                   relax_U=_num(RELAX_U), relax_k=_num(plan.relax_k),
                                   relax_epsilon=_num(plan.relax_epsilon)),
        "system/blockMeshDict": _block_mesh(column),
        "system/topoSetDict": _fill("system/topoSetDict", actions="\n".join(actions)),
        "system/decomposeParDict": _fill("system/decomposeParDict", nprocs=int(nprocs)),
        "constant/transportProperties": _fill("constant/transportProperties",
                                              nu=_num(scene.air.kinematic_viscosity, "nu")),
        "constant/turbulenceProperties": _fill(
            "constant/turbulenceProperties", c_mu=_num(f.c_mu), c1=_num(f.c1), c2=_num(f.c2),
            sigma_k=_num(f.sigma_k), sigma_epsilon=_num(f.sigma_epsilon)),
        "constant/fvOptions": _fill("constant/fvOptions", drive_x=_num(rows.drive_x, "g_x"),
                                    row_sources="\n".join(row_text)),
        "0/U": _fill("0/U", internal_field=_internal_field(fields["U"], vector=True)),
        "0/p": _fill("0/p"),
        "0/k": _fill("0/k", internal_field=_internal_field(fields["k"]), wall_value=
                     f"uniform {k_wall}"),
        "0/epsilon": _fill("0/epsilon", internal_field=_internal_field(fields["epsilon"]),
                           wall_value=f"uniform {eps_wall}"),
        "0/nut": _fill("0/nut", internal_field=_internal_field(fields["nut"]),
                       roughness_height=_num(f.roughness_height, "Ks"),
                       roughness_constant=_num(f.roughness_constant, "Cs")),
    }
    assert set(out) == set(CASE_FILES)
    return out


#: the grains' fields sandflow writes into a case (0/ and the last time directory), for
#: ParaView and pyvista: name -> (class, OpenFOAM dimensions, what, unit). Prefixed, so they
#: never clash with OpenFOAM's own (its ``C`` is the cell centres, sandflow's C the grain
#: volume fraction)
GRAIN_FIELDS = {
    "sandflow_dragCoefficient": ("volScalarField", "[0 0 -1 0 0 0 0]",
                                 "drag coefficient beta of the grains on the air", "1/s"),
    "sandflow_grainVolumeFraction": ("volScalarField", "[0 0 0 0 0 0 0]",
                                     "grain volume fraction C", "1"),
    "sandflow_grainVelocity": ("volVectorField", "[0 1 -1 0 0 0 0]",
                               "drag-weighted grain velocity u_p (x)", "m/s"),
    "sandflow_dragForceDensity": ("volVectorField", "[1 -2 -2 0 0 0 0]",
                                  "drag force density on the air rho beta (u_p - U) (x)",
                                  "N/m^3"),
}


def grain_field_values(scene: Scene, sources: GrainSources | None, U_m_per_s,
                       n: int) -> dict[str, np.ndarray]:
    """The values of GRAIN_FIELDS per cell (column order) for these sources under the wind
    U (the force density's U; zeros without sources)."""
    src = sources if sources is not None else GrainSources.none(n)
    beta = np.asarray(src.beta_per_s, float)
    u_p = np.asarray(src.u_p_m_per_s, float)
    return {"sandflow_dragCoefficient": beta,
            "sandflow_grainVolumeFraction": np.asarray(src.concentration, float),
            "sandflow_grainVelocity": u_p,
            "sandflow_dragForceDensity": scene.air.density * beta * (u_p - np.asarray(
                U_m_per_s, float)) + 0.0}          # + 0.0: no "-0.0" where beta is 0


def grain_field_files(scene: Scene, sources: GrainSources | None, U_m_per_s, n: int,
                      location: str) -> dict[str, str]:
    """{field name: file text} of GRAIN_FIELDS for the time directory ``location``."""
    values = grain_field_values(scene, sources, U_m_per_s, n)
    out = {}
    for name, (cls, dims, what, unit) in GRAIN_FIELDS.items():
        vector = cls == "volVectorField"
        zero = "uniform (0 0 0)" if vector else "uniform 0"
        out[name] = (
            "/*--------------------------------*- C++ -*----------------------------------*\\\n"
            f"  Written by sandflow (harness/wind/openfoam/foam_case.py): {what}, {unit}.\n"
            "  Not read by simpleFoam; for ParaView and pyvista (docs/openfoam.md).\n"
            "\\*---------------------------------------------------------------------------*/\n"
            f"FoamFile\n{{\n    version     2.0;\n    format      ascii;\n"
            f"    class       {cls};\n    location    \"{location}\";\n"
            f"    object      {name};\n}}\n\n"
            f"dimensions      {dims};\n\n"
            f"internalField   {_internal_field(values[name], vector=vector)};\n\n"
            "boundaryField\n{\n"
            f"    floor\n    {{\n        type            calculated;\n"
            f"        value           {zero};\n    }}\n"
            "    top\n    {\n        type            symmetryPlane;\n    }\n"
            "    left\n    {\n        type            cyclic;\n    }\n"
            "    right\n    {\n        type            cyclic;\n    }\n"
            "    frontAndBack\n    {\n        type            empty;\n    }\n}\n")
    return out


#: the dictionaries sandflow edits between segments; each is kept as written in NAME.orig
EDITED = ("system/controlDict", "system/fvSolution")
FOAM_FILE = "case.foam"   # empty: what ParaView's OpenFOAM reader opens


def write_case(files: dict[str, str], case_dir: Path) -> Path:
    """Write case_files' output under case_dir (the only function here that does I/O),
    with FOAM_FILE and a NAME.orig copy of every EDITED dictionary (commands.sh's replay
    starts from those)."""
    case_dir = Path(case_dir)
    for rel, text in files.items():
        path = case_dir / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        if rel in EDITED:
            path.with_name(path.name + ".orig").write_text(text)
    (case_dir / FOAM_FILE).write_text("")
    return case_dir
