"""Typed, frozen scene: everything one run needs, in SI units.

Each section is a frozen dataclass. Every field carries metadata: its unit, a
one-line description, the rule it must obey and where its default comes from.
The loader (``loader.py``) validates a TOML table against these rules once, at the
edge; the rest of the code trusts a ``Scene``.

A default of ``None`` means "derived from other keys" (see ``resolve`` in
``loader.py``); a resolved scene has no ``None`` left except where ``None`` is a
meaningful choice (documented on the field).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from .modes import MODES


def spec(default: Any, unit: str, doc: str, rule: str = "positive", *,
         choices: tuple = (), source: str = "paper") -> Any:
    """A scene field with its unit, doc, validation rule and origin of its default.

    rule: positive | nonneg | fraction (0 < x < 1) | unit_interval (0 <= x <= 1)
          | int_positive | int_nonneg | choice | bool | any_float
    source: where the default comes from (paper, departure: why, derived, ...).
    """
    return field(default=default, metadata=dict(unit=unit, doc=doc, rule=rule,
                                                choices=choices, source=source))


@dataclass(frozen=True)
class Air:
    density: float = spec(1.2, "kg/m^3", "air density rho", source="standard air (paper silent)")
    kinematic_viscosity: float = spec(1.5e-5, "m^2/s", "air kinematic viscosity nu",
                                      source="standard air at 20 C (paper silent)")


@dataclass(frozen=True)
class Sand:
    diameter: float = spec(3.0e-4, "m", "mean grain diameter d")
    density: float = spec(2650.0, "kg/m^3", "grain density sigma", source="quartz (paper silent)")
    polydispersity: float = spec(0.2, "1", "relative half-width of a uniform diameter "
                                 "distribution: d_i in d*(1 +- p); 0 = uniform grains",
                                 rule="unit_interval",
                                 source="departure: uniform discs crystallise and the bed "
                                        "slides as a plug (docs/model.md)")


@dataclass(frozen=True)
class Domain:
    height: float = spec(0.80, "m", "height of the fluid domain above the initial bed surface h")


@dataclass(frozen=True)
class Wind:
    u_star: float = spec(0.60, "m/s", "friction velocity that drives the flow: body force "
                         "g_x = u_star^2 / domain.height, so the total stress extrapolates to "
                         "rho u_star^2 at the initial bed surface")
    von_karman: float = spec(0.41, "1", "von Karman constant kappa (initial log law and wall "
                             "functions)", rule="fraction")
    roughness_length: float | None = spec(None, "m", "y0 of the initial log law "
                                          "U = u*/kappa ln((y+y0)/y0); default d/30",
                                          source="paper (consistent with U(0.8 m) = 16.53 m/s)")


@dataclass(frozen=True)
class Bed:
    grains: int | None = spec(1000, "1", "number of grains (0 = wind-only run, no DEM); "
                              "give either grains or width", rule="int_nonneg")
    depth: float = spec(0.04, "m", "depth of the initial bed below its surface (y = 0)")
    width: float | None = spec(None, "m", "periodic width of the DEM slab; default derived "
                               "from grains, depth and packing_fraction", source="derived")
    packing_fraction: float = spec(0.80, "1", "2-D area fraction of the poured bed used to "
                                   "derive width from grains (or grains from width)",
                                   rule="fraction", source="measured: settled pour of +-20% discs")
    seed: int = spec(1, "1", "random seed of the pour", rule="int_nonneg", source="arbitrary")
    launch_grains: int | None = spec(None, "1", "seeded start from rest: after the settle, "
                                     "this many of the highest surface grains (the highest "
                                     "in each of as many equal strips of the width) are "
                                     "launched once, downwind at 30 degrees to the "
                                     "horizontal; 0 = pure start from rest (runs started "
                                     "with --from are not seeded); default 8 in the "
                                     "concurrent coupling mode, 0 in the alternating mode",
                                     rule="int_nonneg",
                                     source="derived: 8 chosen by trying (from rest transport "
                                            "never started at u* = 0.30 and 0.35 m/s; 8 or 16 "
                                            "ended at the same flux); 0 when alternating, where "
                                            "the burst is frozen into a whole stage (quick at "
                                            "0.6: 2 of 3 seeded pours unconverged at 40 "
                                            "iterations, docs/coupling.md)")
    floor: str = spec("flat", "-", "what the bed rests on: 'flat' (a frictional plane at "
                      "y = 0) or 'grains' (a row of fixed grains of diameter d, spaced "
                      "width / floor(width / d), centres at d/2 on the plane: they count "
                      "among bed.grains, are never integrated and act as of infinite mass)",
                      rule="choice", choices=("flat", "grains"),
                      source="flat: the first build; grains: what DEM sediment-transport "
                             "models use, and what stops a uniform bed sliding as a plug "
                             "(docs/creep.md)")
    launch_speed: float = spec(1.5, "m/s", "speed of the launched grains (bed.launch_grains)",
                               source="chosen by trying (quick): launched at 1.0 m/s the "
                                      "transport died out at u* = 0.30 and 0.35 m/s, at 1.5 "
                                      "m/s it lived on")


@dataclass(frozen=True)
class Contact:
    stiffness: float | None = spec(148.0, "N/m", "normal spring constant k_n "
                                   "(LAMMPS gran/hooke/history kn); omit it to derive it "
                                   "from target_overlap",
                                   source="departure: paper's step implies ~0.09 N/m, "
                                          "which lets the bed sink through the floor")
    target_overlap: float | None = spec(None, "1", "if set (and stiffness omitted): k_n such "
                                        "that a head-on impact at impact_speed overlaps by "
                                        "this fraction of d", rule="fraction", source="option")
    impact_speed: float = spec(3.0, "m/s", "impact speed used for target_overlap and for "
                               "the reported impact overlap", source="typical saltation impact")
    restitution: float = spec(0.9, "1", "normal coefficient of restitution e of a "
                              "grain-grain impact (sets gamma_n)", rule="fraction",
                              source="paper silent; quartz grains ~0.9; with 0.7 saltation "
                                     "died out on quick (docs/model.md)")
    friction: float = spec(0.5, "1", "Coulomb friction coefficient mu (grain-grain and "
                           "grain-floor)", rule="nonneg", source="quartz (paper silent)")
    stiffness_ratio: float = spec(2.0 / 7.0, "1", "k_t / k_n (LAMMPS default for kt NULL)",
                                  rule="nonneg", source="LAMMPS default")
    tangential_damping_ratio: float = spec(0.5, "1", "gamma_t / gamma_n (LAMMPS default "
                                           "for gammat NULL)", rule="nonneg",
                                           source="LAMMPS default")
    inertia: str = spec("disc", "-", "rotational inertia: 'sphere' (2/5 m r^2) or 'disc' "
                        "(1/2 m r^2, LAMMPS nve/sphere disc; the paper's eq. 13 is disc-like)",
                        rule="choice", choices=("sphere", "disc"), source="paper eq. 13")
    rolling_friction: float = spec(0.0, "1", "rolling resistance coefficient mu_r: the "
                                   "rolling torque of a contact is held to mu_r R F_n "
                                   "(R = r_i r_j / (r_i + r_j)); 0 turns it off (native DEM "
                                   "only: LAMMPS gran/hooke/history has none)",
                                   rule="nonneg",
                                   source="Ai, Chen, Rotter & Ooi 2011 (Powder Technol. 206, "
                                          "269), model C; off in the paper")
    rolling_damping: float = spec(0.3, "1", "critical damping ratio eta_r of the rolling "
                                  "spring (acts below the limit mu_r R F_n)", rule="fraction",
                                  source="Ai et al. 2011: 0.3")


@dataclass(frozen=True)
class Dem:
    steps_per_contact: float = spec(10.0, "1", "time step = contact time / steps_per_contact",
                                    source="departure: paper's 2e-4 s is unstable (docs/model.md)")
    time_step: float | None = spec(None, "s", "explicit DEM time step; overrides "
                                   "steps_per_contact", source="option")
    allow_unstable: bool = spec(False, "-", "run even if the step exceeds the stable limit "
                                "(for stability studies only)", rule="bool", source="safety")
    settle_time: float = spec(0.3, "s", "simulated time to let the poured bed settle "
                              "before the wind acts", source="measured: bed at rest by then")
    check_interval: float = spec(0.05, "s", "simulated time of one averaging interval of "
                                 "the DEM convergence check (paper: 'every fixed interval')",
                                 source="chosen (short stages, see docs/model.md)")
    tolerance: float = spec(0.05, "1", "DEM stage converged when the interval-averaged "
                            "grain velocity profile and flux change by less than this "
                            "(relative) between intervals", rule="fraction", source="chosen")
    min_intervals: int = spec(2, "1", "minimum averaging intervals per DEM stage",
                              rule="int_positive", source="chosen")
    max_time: float = spec(0.1, "s", "cap on simulated time of one DEM stage",
                           source="departure: the paper runs each stage to convergence; long "
                                  "frozen-wind stages let saltation die (docs/model.md)")
    bin_height: float = spec(1.0, "d", "height of the statistics bins, in grain diameters",
                             source="chosen")
    sample_every: int = spec(20, "1", "steps between statistics samples", rule="int_positive",
                             source="chosen")
    sleep: bool = spec(True, "-", "native DEM only: put grains at rest to sleep (not "
                       "integrated, their contacts with other sleepers kept but not "
                       "evaluated) until an awake grain disturbs them (docs/dem.md)",
                       rule="bool", source="departure: the paper integrates every grain")
    sleep_speed: float = spec(0.01, "m/s", "a grain is at rest while its speed and its rim "
                              "speed stay below this", source="measured (docs/dem.md)")
    sleep_distance: float = spec(0.01, "d", "... and it stays within this distance of "
                                 "where it came to rest",
                                 source="measured (docs/dem.md)")
    sleep_time: float = spec(0.01, "s", "a grain at rest for this long, whose touching "
                             "grains are all at rest too, falls asleep",
                             source="measured (docs/dem.md)")
    wake_speed: float = spec(0.01, "m/s", "a sleeper wakes when an awake grain touching it "
                             "moves faster than this (or makes a new contact with it)",
                             source="measured (docs/dem.md)")
    wake_drag: float = spec(0.1, "1", "a sleeper wakes when the wind changes its drag by "
                            "more than this fraction of its buoyant weight",
                            source="measured (docs/dem.md)")
    wind_fluctuations: str = spec("none", "-", "native DEM only: the wind each grain feels; "
                                  "'none': the k-epsilon mean wind U(y); 'drw': U(y) plus "
                                  "an eddy velocity sqrt(2k/3) (z1, z2) of the column's k "
                                  "and epsilon, redrawn after each eddy's interaction time "
                                  "(a discrete random walk, docs/dem.md)", rule="choice",
                                  choices=("none", "drw"),
                                  source="Gosman & Ioannides 1983 (AIAA paper 81-0323, J. "
                                         "Energy 7, 482); the paper: mean wind only")


@dataclass(frozen=True)
class Fluid:
    cells: int = spec(80, "1", "cells above the initial bed surface (geometric grading)",
                      rule="int_positive", source="docs/backends.md (80-cell column)")
    first_cell_height: float = spec(1.0e-3, "m", "height of the cell just above the initial "
                                    "bed surface (and of the uniform bed cells)",
                                    source="docs/backends.md: 1-4 mm gave the same top speed")
    bed_cells: int | None = spec(None, "1", "uniform cells in the bed below y = 0; default "
                                 "round(bed.depth / first_cell_height)", rule="int_nonneg",
                                 source="derived")
    roughness_height: float | None = spec(None, "m", "equivalent sand roughness Ks of the "
                                          "floor wall function; default d", source="derived")
    roughness_constant: float = spec(0.5, "1", "Cs of nutkRoughWallFunction",
                                     rule="unit_interval", source="OpenFOAM default")
    c_mu: float = spec(0.09, "1", "k-epsilon C_mu")
    c1: float = spec(1.44, "1", "k-epsilon C_1epsilon")
    c2: float = spec(1.92, "1", "k-epsilon C_2epsilon")
    c3: float = spec(0.8, "1", "k-epsilon C_3epsilon (buoyancy)", rule="nonneg")
    c4: float = spec(0.0, "1", "k-epsilon C_4epsilon (drag fluctuation in epsilon)",
                     rule="nonneg")
    sigma_k: float = spec(1.0, "1", "k-epsilon sigma_k")
    sigma_epsilon: float = spec(1.3, "1", "k-epsilon sigma_epsilon")
    schmidt: float = spec(1.0, "1", "turbulent Schmidt number Sc (eq. 9)")
    k_drag_closure: float = spec(2.0, "1", "k sink from grain drag: -k_drag_closure * beta * k",
                                 rule="nonneg", source="chosen closure for the paper's f_d term")
    buoyancy: str = spec("frozen", "-", "nu_t in the buoyancy production G (eq. 9): 'live' "
                         "or 'frozen' from the previous wind solve (what OpenFOAM can do)",
                         rule="choice", choices=("live", "frozen"), source="chosen")
    buoyancy_gradient: str = spec("monotone", "-", "dC/dy in G (eq. 9): 'monotone', of the "
                                  "non-increasing least-squares fit of C(y) (inversions between "
                                  "bins are sampling noise of short DEM stages), or 'raw'",
                                  rule="choice", choices=("monotone", "raw"),
                                  source="chosen (docs/wind.md)")
    tolerance: float = spec(1.0e-8, "1", "steady-state residual tolerance of the wind solve",
                            rule="fraction", source="chosen")
    max_iterations: int = spec(60000, "1", "cap on pseudo-time iterations of one wind solve "
                               "(OpenFOAM: SIMPLE iterations at the default relaxation; a 1 m "
                               "column needed > 20000)", rule="int_positive", source="chosen")


@dataclass(frozen=True)
class Coupling:
    relaxation: float = spec(0.5, "1", "under-relaxation of the drag sources between "
                             "coupling iterations (1 = none)", source="chosen")
    wind_tolerance: float = spec(0.05, "1", "converged when max |dU| / U_top between the "
                                 "window means of the wind is below this", rule="fraction",
                                 source="chosen")
    grain_tolerance: float = spec(0.15, "1", "... and the window-mean flux changes by less "
                                  "than this (relative)", rule="fraction", source="chosen")
    max_iterations: int = spec(60, "1", "cap on coupling iterations", rule="int_positive",
                               source="chosen (cost)")
    window: int = spec(8, "1", "iterations averaged for the result and compared with the "
                       "previous as many to judge convergence", rule="int_positive",
                       source="chosen (noise of short stages)")
    mode: str = spec("alternating", "-", "'alternating': the paper's frozen-wind DEM "
                     "stages and steady wind solves in turn; 'concurrent': the wind column "
                     "integrated in time beside the DEM, exchanging wind and drag every "
                     "exchange_interval (docs/coupling.md)", rule="choice",
                     choices=tuple(MODES), source="paper (section 2.3)")
    exchange_interval: float = spec(0.005, "s", "concurrent: simulated time between two "
                                    "exchanges of wind and interval-averaged drag (also the "
                                    "wind's time step)", source="chosen (docs/coupling.md)")
    inertial_height: float = spec(0.02, "m", "concurrent: above this height the air's "
                                  "inertia is scaled by inertial_height / y, so the outer "
                                  "flow relaxes in seconds instead of tens of seconds; the "
                                  "steady state is unchanged", source="measured "
                                  "(docs/coupling.md: e-folding 0.7 s against ~10 s)")
    spin_up: float = spec(1.5, "s", "concurrent: simulated time discarded before averaging",
                          source="measured (docs/coupling.md)")
    target_error: float = spec(0.15, "1", "concurrent: stop when the flux's standard "
                               "error (batch means) is below this fraction of the mean",
                               rule="fraction", source="chosen")
    max_time: float = spec(30.0, "s", "concurrent: cap on simulated time", source="chosen (cost)")
    saturated_start: bool = spec(True, "-", "a run from rest starts instead from the saturated "
                                 "state of an earlier converged run of the same grains, "
                                 "geometry and u* where one is kept (the user's cache or the "
                                 "states shipped for the built-in scenes; "
                                 "harness/coupling/saturated.py), with "
                                 "coupling.saturated_spin_up in place of spin_up",
                                 rule="bool", source="chosen (docs/tradeoff.md)")
    saturated_spin_up: float = spec(0.3, "s", "simulated time discarded after a saturated "
                                    "start (and by each copy of a run on several copies)",
                                    rule="nonneg", source="measured (docs/tradeoff.md)")
    min_window: float = spec(5.0, "s", "concurrent: shortest averaging window the run may stop "
                             "on (the flux's error from a shorter one comes out low)",
                             source="measured (docs/coupling.md: 2.5 s windows' errors 1.8x "
                             "too small)")


@dataclass(frozen=True)
class Output:
    figures: bool = spec(True, "-", "write the figures", rule="bool", source="chosen")
    snapshot_interval: float = spec(0.05, "s", "simulated time between grain snapshots "
                                    "kept from the final DEM stage", source="chosen")


#: what the solvers can do: a value outside [low, high] is refused (exit 2) with the why.
#: (None: no bound on that side.) docs/scene.md shows them.
BOUNDS: dict[str, tuple] = {
    "air.density": (1e-2, 1e2, "a gas"),
    "air.kinematic_viscosity": (1e-7, 1e-2, "a gas"),
    "sand.diameter": (1e-5, 1e-2, "sand and fine gravel; the drag law (eq. 14) and the "
                      "wall function assume grains far smaller than the domain"),
    "sand.density": (None, 2e4, "a mineral"),
    "domain.height": (1e-3, 100.0, "a boundary layer the column can resolve"),
    "wind.u_star": (1e-3, 5.0, "beyond 5 m/s grains leave any domain of this model; below "
                    "1 mm/s nothing moves and the stresses underflow"),
    "wind.roughness_length": (1e-9, 1.0, "a surface roughness"),
    "bed.grains": (None, 2_000_000, "memory: a DEM of more grains does not fit this machine "
                   "class (use the cost guard to plan)"),
    "bed.depth": (None, 10.0, "a bed"),
    "bed.packing_fraction": (0.3, 0.9069, "a 2-D packing: 0.9069 is the hexagonal maximum"),
    "bed.launch_speed": (None, 20.0, "a saltation speed"),
    "contact.stiffness": (1e-6, 1e9, "a contact spring"),
    "contact.target_overlap": (1e-6, 0.5, "an overlap the spring model holds"),
    "contact.impact_speed": (1e-3, 100.0, "a grain impact"),
    "contact.friction": (None, 10.0, "a friction coefficient"),
    "contact.stiffness_ratio": (None, 10.0, "k_t / k_n of an elastic contact is below 1"),
    "contact.tangential_damping_ratio": (None, 10.0, "a damping ratio"),
    "contact.rolling_friction": (None, 1.0, "a rolling resistance coefficient (the torque "
                                 "limit mu_r R F_n reaches the grain's radius at 1)"),
    "dem.steps_per_contact": (1.0, 1e4, "at least one step per contact; beyond 1e4 the run "
                              "cannot finish"),
    "dem.time_step": (1e-10, 1e-2, "a DEM step"),
    "dem.settle_time": (None, 100.0, "a bed settles in well under a second"),
    "dem.check_interval": (1e-4, 100.0, "an averaging interval"),
    "dem.max_time": (None, 1e4, "a stage"),
    "dem.bin_height": (0.1, 1000.0, "bins of 0.1-1000 grain diameters"),
    "dem.sample_every": (None, 1_000_000, "a sampling interval"),
    "dem.sleep_speed": (None, 10.0, "a speed of rest, far below saltation speeds"),
    "dem.sleep_distance": (None, 1.0, "a creep distance below one grain diameter"),
    "dem.sleep_time": (None, 100.0, "a time at rest"),
    "dem.wake_speed": (None, 10.0, "a speed that disturbs a resting bed"),
    "dem.wake_drag": (None, 1e3, "a drag change in buoyant weights"),
    "fluid.c_mu": (1e-3, 1.0, "a k-epsilon C_mu (0.09 standard); 1e-300 converged to a "
                   "12 km/s wind"),
    "fluid.c1": (0.1, 10.0, "a k-epsilon constant (1.44 standard)"),
    "fluid.c2": (0.1, 10.0, "a k-epsilon constant (1.92 standard)"),
    "fluid.c3": (None, 10.0, "a k-epsilon constant"),
    "fluid.c4": (None, 10.0, "a k-epsilon constant"),
    "fluid.sigma_k": (0.1, 10.0, "a turbulent Prandtl number (1.0 standard)"),
    "fluid.sigma_epsilon": (0.1, 10.0, "a turbulent Prandtl number (1.3 standard)"),
    "fluid.schmidt": (0.1, None, "a turbulent Schmidt number (1.0 standard; a large one, "
                      "e.g. 1e12, switches the grains' stratification term off)"),
    "fluid.k_drag_closure": (None, 100.0, "a closure coefficient"),
    "fluid.cells": (None, 100_000, "a 1-D column"),
    "fluid.first_cell_height": (1e-7, None, "a cell the wall function can use"),
    "fluid.bed_cells": (None, 100_000, "a 1-D column"),
    "fluid.roughness_height": (None, 1.0, "a sand roughness"),
    "fluid.max_iterations": (None, 10_000_000, "an iteration cap"),
    "coupling.max_iterations": (None, 100_000, "an iteration cap"),
    "coupling.exchange_interval": (1e-6, 1.0, "an exchange of a few DEM steps or more"),
    "coupling.inertial_height": (1e-4, None, "a height in the column"),
    "coupling.spin_up": (None, 1e4, "a spin-up"),
    "coupling.saturated_spin_up": (None, 1e4, "a spin-up"),
    "coupling.max_time": (None, 1e5, "a run"),
    "coupling.min_window": (None, 1e5, "an averaging window"),
    "output.snapshot_interval": (1e-5, None, "a snapshot interval"),
}


SECTIONS: dict[str, type] = {
    "air": Air, "sand": Sand, "domain": Domain, "wind": Wind, "bed": Bed,
    "contact": Contact, "dem": Dem, "fluid": Fluid, "coupling": Coupling, "output": Output,
}


@dataclass(frozen=True)
class Scene:
    name: str
    air: Air
    sand: Sand
    domain: Domain
    wind: Wind
    bed: Bed
    contact: Contact
    dem: Dem
    fluid: Fluid
    coupling: Coupling
    output: Output

    @property
    def has_grains(self) -> bool:
        return bool(self.bed.grains)

    def to_dict(self) -> dict:
        """Plain nested dict (TOML-writable: no None values)."""
        out: dict = {"name": self.name}
        for sec in SECTIONS:
            obj = getattr(self, sec)
            out[sec] = {f.name: getattr(obj, f.name) for f in fields(obj)
                        if getattr(obj, f.name) is not None}
        if not self.has_grains:   # a wind-only scene: width 0 is derived, not a given value
            out["bed"].pop("width", None)
        return out


def unit_of(path: str) -> str:
    """The unit of scene key `path` ("section.key"), as its metadata gives it ("1" for a
    pure number, "-" for a switch or a name); KeyError for a key that does not exist."""
    section, _, key = path.partition(".")
    for f in fields(SECTIONS[section]):
        if f.name == key:
            return f.metadata["unit"]
    raise KeyError(path)
