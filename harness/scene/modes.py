"""The coupling modes, one entry each: what a scene's ``coupling.mode`` means for the keys
that tie to it (issue 40: the mode was a string compared in five files).

This is the scene's half of the registry: the rules a scene check, a cost estimate and the
run's start ask of a mode, with no solver in sight. The coupling's half
(``harness.coupling.modes``) builds each mode's coupler for the runner; a test holds the
two to the same names.

    alternating  a DEM stage under a frozen wind, then a steady wind solve under the stage's
                 drag, in turn, until both stop changing (the paper's section 2.3)
    concurrent   the wind column integrated in time beside the grains, exchanging drag and
                 wind every coupling.exchange_interval; a time average with its error
"""
from __future__ import annotations

from dataclasses import dataclass

from ..errors import SceneError


@dataclass(frozen=True)
class Mode:
    """One coupling mode's rules over scene keys (SI units: seconds)."""
    name: str
    #: one line for help texts and `check`
    summary: str
    #: the wind is integrated in time beside the grains (a wind backend with a time step
    #: and a grain backend that advances by intervals are needed)
    in_time: bool
    #: --copies pools copies of one run into one answer
    poolable: bool
    #: bed.launch_grains when the scene leaves it unset (the seeded start)
    launch_grains: int
    #: the key that caps the simulated time, for a cost refusal to name
    cap_key: str

    def simulated_time_s(self, scene) -> float:
        """The DEM's worst-case simulated time after the settle, s."""
        c = scene.coupling
        return c.max_time if self.in_time else c.max_iterations * scene.dem.max_time

    def fluid_solves(self, scene) -> float:
        """Worst-case count of wind solves (an exchange of the concurrent mode counts as
        one; the clear-air and final solves as two)."""
        c = scene.coupling
        return 2 + (c.max_time / c.exchange_interval if self.in_time else c.max_iterations)

    def cap_text(self, scene) -> str:
        """The cap on simulated time, in words, for a cost refusal."""
        c = scene.coupling
        if self.in_time:
            return f"coupling.max_time = {c.max_time:g} s"
        return (f"coupling.max_iterations = {c.max_iterations} x dem.max_time = "
                f"{scene.dem.max_time:g} s")

    def check(self, scene) -> None:
        """Refuse (SceneError, exit 2) what this mode cannot run."""
        c = scene.coupling
        if not self.in_time:
            return
        if c.max_time <= c.spin_up:
            raise SceneError(f"coupling.max_time = {c.max_time} s: must exceed coupling."
                             f"spin_up = {c.spin_up} s, or nothing is left to average",
                             "coupling.max_time", c.max_time)
        if c.exchange_interval > scene.dem.check_interval * (1 + 1e-9):
            raise SceneError(f"coupling.exchange_interval = {c.exchange_interval} s: must "
                             f"not exceed dem.check_interval = {scene.dem.check_interval} s "
                             "(a block of the statistics holds whole exchanges)",
                             "coupling.exchange_interval", c.exchange_interval)

    def warnings(self, scene) -> list[str]:
        """What `check` warns of for this mode (the run says it too when it starts)."""
        c, dem = scene.coupling, scene.dem
        out = []
        if not self.in_time and dem.max_time < dem.check_interval * (1 - 1e-9):
            out.append(f"dem.max_time = {dem.max_time:g} s is shorter than one "
                       f"dem.check_interval ({dem.check_interval:g} s): a DEM stage runs "
                       f"whole intervals, so each runs {dem.check_interval:g} s")
        if not self.in_time and 2 * c.window > c.max_iterations:
            out.append(f"coupling.window = {c.window}: convergence compares two windows, "
                       f"and 2 x window exceeds coupling.max_iterations = "
                       f"{c.max_iterations}: this run can stop only unconverged")
        return out


MODES: dict[str, Mode] = {
    "alternating": Mode(
        "alternating", "the paper's method: a DEM stage under a frozen wind, then a steady "
        "wind solve under its drag, in turn", in_time=False, poolable=False, launch_grains=0,
        cap_key="coupling.max_iterations"),
    "concurrent": Mode(
        "concurrent", "the wind integrated in time beside the grains; a time average with "
        "its error", in_time=True, poolable=True, launch_grains=8,
        cap_key="coupling.max_time"),
}


def mode_of(scene) -> Mode:
    """The registry's entry for scene.coupling.mode (the scene's choices are MODES' keys,
    so a loaded scene always has one)."""
    try:
        return MODES[scene.coupling.mode]
    except KeyError:
        raise SceneError(f"coupling.mode = {scene.coupling.mode!r}: one of "
                         f"{', '.join(MODES)}", "coupling.mode", scene.coupling.mode) from None
