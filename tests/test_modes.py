"""The coupling-mode registry (issue 40): one entry per mode in the scene's half (what the
mode means for the scene's keys) and the coupling's half (its coupler), the same names in
both and in the scene's choices, and the rules the estimates and checks take from it."""
from __future__ import annotations

import pytest

from reference import TINY_ALTERNATING, TINY_CONCURRENT
from harness.coupling.modes import COUPLERS, RunContext, coupler_for
from harness.coupling.protocol import CouplerProtocol
from harness.errors import SceneError
from harness.scene import load, report
from harness.scene.derived import resources
from harness.scene.model import Coupling
from harness.scene.modes import MODES, mode_of


def test_the_two_halves_and_the_scene_name_the_same_modes():
    choices = Coupling.__dataclass_fields__["mode"].metadata["choices"]
    assert set(MODES) == set(COUPLERS) == set(choices) == {"alternating", "concurrent"}
    for name, mode in MODES.items():
        assert mode.name == name


def test_the_estimates_take_the_mode_s_simulated_time():
    alt = load("quick", [*TINY_ALTERNATING, "coupling.max_iterations=7", "dem.max_time=0.2"])
    con = load("quick", [*TINY_CONCURRENT, "coupling.max_time=3"])
    assert mode_of(alt).simulated_time_s(alt) == pytest.approx(7 * 0.2)
    assert mode_of(con).simulated_time_s(con) == pytest.approx(3.0)
    # the DEM's worst case: (settle + the mode's time) steps x grains at the stated rate
    from harness.scene.derived import DEM_COST_RATE, contact_parameters
    for s in (alt, con):
        dem = (s.dem.settle_time + mode_of(s).simulated_time_s(s)) \
            / contact_parameters(s).time_step_s * s.bed.grains / DEM_COST_RATE
        r = resources(s)
        assert r["worst_case_cpu_s"] - r["worst_case_fluid_cpu_s"] == pytest.approx(dem, rel=1e-9)
    assert mode_of(con).fluid_solves(con) == pytest.approx(2 + 3 / con.coupling.exchange_interval)
    assert mode_of(alt).fluid_solves(alt) == 2 + 7


def test_mode_rules_reach_the_scene_checks():
    # the concurrent mode refuses a window that cannot exist; the alternating one does not care
    with pytest.raises(SceneError) as e:
        load("quick", [*TINY_CONCURRENT, "coupling.max_time=0.1", "coupling.spin_up=0.2"])
    assert e.value.field == "coupling.max_time"
    load("quick", [*TINY_ALTERNATING, "coupling.max_time=0.1", "coupling.spin_up=0.2"])
    # the seeded start's default comes from the mode
    assert load("quick", TINY_CONCURRENT).bed.launch_grains == MODES["concurrent"].launch_grains
    assert load("quick", TINY_ALTERNATING).bed.launch_grains == MODES["alternating"].launch_grains
    # the alternating mode's warnings, from its entry
    w = report(load("quick", [*TINY_ALTERNATING, "dem.max_time=0.001"])).get("warnings", [])
    assert any("shorter than one dem.check_interval" in t for t in w), w


def test_each_mode_builds_a_coupler_that_answers_the_protocol(tmp_path):
    from harness.backends import grain_solver, wind_solver
    from harness.wind.grid import column
    for name, tiny in (("alternating", TINY_ALTERNATING), ("concurrent", TINY_CONCURRENT)):
        scene = load("quick", tiny)
        assert coupler_for(scene) is COUPLERS[name]
        wind = wind_solver("native", scene)
        grains = grain_solver("native", scene, column(scene))
        assert COUPLERS[name].refusal(wind, grains) is None
        c = COUPLERS[name].build(RunContext(
            scene, wind, grains, run_dir=tmp_path, progress=None, on_iteration=None,
            on_wind=None, stage_dir=lambda it, kind: tmp_path, resume=False, start=None,
            identity={}, start_record={}))
        assert isinstance(c, CouplerProtocol) and type(c).__name__.lower().startswith(
            {"alternating": "coupler", "concurrent": "concurrent"}[name])
    # a scene without grains couples nothing, whatever its mode: the one steady solve
    assert coupler_for(load("quick", [*TINY_CONCURRENT, "bed.grains=0"])) is COUPLERS["alternating"]


def test_check_says_how_each_mode_starts(capsys):
    """An alternating run discards no spin-up: check says it starts its stages at once
    (it said 'spin-up 1.5 s' for paper when paper became alternating); a concurrent one
    names its spin-up."""
    import json
    from harness.cli import main
    for name, extra, want, not_want in (("paper", [], "then stages of dem.max_time", "spin-up"),
                                        ("paper", ["--set", "coupling.mode=concurrent"],
                                         "spin-up", "stages")):
        assert main(["check", name, "--json", *extra]) == 0
        start = json.loads(capsys.readouterr().out)["start"]
        assert want in start and not_want not in start, start
