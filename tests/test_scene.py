"""The scene loader: defaults, every rejection and its message, --set, round trip."""
from __future__ import annotations

import math
import tomllib

import pytest

from harness.errors import SceneError
from harness.scene import contact_parameters, dumps, load, report
from harness.scene.loader import build
from harness.physics import contact as pc


def test_paper_defaults_are_the_papers_run():
    s = load("paper")
    assert s.domain.height == 0.80
    assert s.sand.diameter == 3.0e-4
    assert s.bed.depth == 0.04
    # the one departure in the bed: 20000 grains (145 d wide) instead of the paper's
    # ~1000, whose 7.4 d slab loses its transport; 16 grains in flight expected (paper.toml)
    assert s.bed.grains == 20000 and 140 < s.bed.width / s.sand.diameter < 150
    assert s.wind.u_star == 0.60
    assert math.isclose(s.wind.roughness_length, s.sand.diameter / 30)
    f = s.fluid
    assert (f.c_mu, f.c1, f.c2, f.sigma_k, f.sigma_epsilon, f.c3, f.schmidt, f.c4) == \
        (0.09, 1.44, 1.92, 1.0, 1.3, 0.8, 1.0, 0.0)
    # the initial log law reaches the paper's 16.53 m/s at 0.80 m
    u = s.wind.u_star / s.wind.von_karman * math.log((0.8 + s.wind.roughness_length)
                                                     / s.wind.roughness_length)
    assert abs(u - 16.53) < 0.05
    # with the paper's grain count, about 7 grains wide, as docs/model.md says
    narrow = load("paper", ["bed.grains=1000"])
    assert 6.5 < narrow.bed.width / narrow.sand.diameter < 8.5


def test_resolved_scene_round_trips():
    for name in ("paper", "quick"):
        s = load(name)
        raw = tomllib.loads(dumps(s))
        assert build(raw.pop("name"), raw) == s


def test_scene_loads_from_a_path(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text('[wind]\nu_star = 0.4\n[bed]\ngrains = 0\n')
    s = load(p)
    assert s.name == "mine" and s.wind.u_star == 0.4 and not s.has_grains


def test_set_overrides_with_validation():
    s = load("quick", ["wind.u_star=0.5", "contact.inertia=sphere", "bed.seed=7"])
    assert s.wind.u_star == 0.5 and s.contact.inertia == "sphere" and s.bed.seed == 7
    with pytest.raises(SceneError, match="wind.u_star = -1.0: must be > 0"):
        load("quick", ["wind.u_star=-1"])
    with pytest.raises(SceneError, match="expected section.key=value"):
        load("quick", ["wind.u_star"])
    with pytest.raises(SceneError, match="section.key"):
        load("quick", ["u_star=3"])


@pytest.mark.parametrize("override, pattern", [
    ("wind.u_stat=0.6", r"unknown key 'wind.u_stat' \(did you mean 'u_star'\?\)"),
    ("wnd.u_star=0.6", r"unknown section 'wnd' \(did you mean 'wind'\?\)"),
    ("wind.u_star='fast'", r"wind.u_star = 'fast': must be a number \(m/s\)"),
    ("wind.u_star=true", r"must be a number"),
    ("wind.u_star=0", r"wind.u_star = 0.0: must be > 0"),
    ("wind.u_star=nan", r"must be finite"),
    ("wind.u_star=inf", r"must be finite"),
    ("bed.grains=10.5", r"bed.grains = 10.5: must be a whole number"),
    ("bed.grains=-3", r"bed.grains = -3: must be a whole number >= 0"),
    ("contact.restitution=1.5", r"strictly between 0 and 1"),
    ("contact.inertia='cube'", r"must be one of 'sphere', 'disc'"),
    ("dem.allow_unstable=3", r"must be true or false"),
    ("bed.depth=1.5", r"bed.depth = 1.5 m: the bed must be shallower than domain.height"),
    ("bed.grains=5", r"at least 3 largest grain diameters wide"),
    ("dem.steps_per_contact=2", r"exceeds the stable limit .* dem.allow_unstable"),
    ("dem.time_step=2e-4", r"dem.time_step = 0.0002: DEM step 0.0002 s exceeds the stable"),
    ("fluid.first_cell_height=0.02", r"exceed domain.height"),
    ("sand.density=1.0", r"must exceed air.density"),
])
def test_rejections_name_field_value_and_rule(override, pattern):
    with pytest.raises(SceneError, match=pattern):
        load("quick", [override])


def test_unstable_step_runs_when_forced():
    s = load("quick", ["dem.steps_per_contact=2", "dem.allow_unstable=true"])
    cp = contact_parameters(s)
    assert cp.time_step_s > cp.critical_time_step_s


def test_grains_and_width_exclusive(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("[bed]\ngrains = 300\nwidth = 0.01\ndepth = 0.01\n[domain]\nheight = 0.2\n")
    with pytest.raises(SceneError, match="give one of"):
        load(p)
    p.write_text("[bed]\nwidth = 0.003\ndepth = 0.01\n[domain]\nheight = 0.2\n")
    s = load(p)
    area = math.pi / 4 * s.sand.diameter ** 2
    assert s.bed.grains == round(0.003 * 0.01 * s.bed.packing_fraction / area)


def test_file_errors(tmp_path):
    with pytest.raises(SceneError, match="no such file"):
        load(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[wind\nu_star = 1\n")
    with pytest.raises(SceneError, match="malformed TOML"):
        load(bad)
    with pytest.raises(SceneError, match="is a directory"):
        load(tmp_path)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("wind = 3\n")
    with pytest.raises(SceneError, match="must be a table"):
        load(wrong)


def test_target_overlap_sets_the_stiffness():
    s = load("quick", ["contact.target_overlap=0.02"])
    cp = contact_parameters(s)
    overlap = pc.impact_overlap_m(cp.kn_n_per_m, s.contact.impact_speed, cp.m_eff_kg)
    assert math.isclose(overlap, 0.02 * s.sand.diameter, rel_tol=1e-12)


def test_derived_contact_parameters_reproduce_restitution_and_step():
    s = load("paper")
    cp = contact_parameters(s)
    assert math.isclose(pc.restitution(cp.kn_n_per_m, cp.m_eff_kg, cp.gamma_n_per_s),
                        s.contact.restitution, rel_tol=1e-12)
    # the step resolves the contact of the smallest pair (d (1 - p)) by steps_per_contact
    d_min = s.sand.diameter * (1 - s.sand.polydispersity)
    m_min = 0.5 * pc.inertial_mass_kg(d_min, s.sand.density, s.air.density)
    tc_min = pc.contact_time_s(cp.kn_n_per_m, m_min, cp.gamma_n_per_s)
    assert math.isclose(tc_min / cp.time_step_s, s.dem.steps_per_contact, rel_tol=1e-12)
    # docs/backends.md's working set: kn = 148 N/m, e = 0.7 -> gamma_n ~ 2.0e4 1/s
    mono = contact_parameters(load("paper", ["contact.restitution=0.7",
                                             "sand.polydispersity=0"]))
    assert abs(mono.gamma_n_per_s - 2.0e4) / 2.0e4 < 0.01
    # monodisperse, every pair is the smallest: the mean pair's steps are the scene's 7
    assert math.isclose(mono.steps_per_contact, s.dem.steps_per_contact, rel_tol=1e-12)
    # the paper's own step is refused
    with pytest.raises(SceneError):
        load("paper", ["dem.time_step=2e-4"])


def test_report_numbers():
    r = report(load("paper"))
    assert abs(r["threshold_u_star_m_per_s"] - 0.1 * math.sqrt(
        (2650 - 1.2) / 1.2 * 9.81 * 3e-4)) < 1e-12
    assert 0.08 < r["kawamura_flux_kg_per_m_s"] < 0.09
    assert r["time_step_s"] < r["stable_time_step_s"]
    r0 = report(load("quick", ["bed.grains=0"]))
    assert "dem" in r0 and "time_step_s" not in r0
