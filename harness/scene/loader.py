"""Load a scene from TOML, apply ``--set`` overrides, validate, fill derived defaults.

Everything a user can get wrong is caught here and raised as ``SceneError`` naming the
field, the value and the rule. Nothing downstream validates again.
"""
from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import fields, replace
from importlib import resources
from pathlib import Path

from ..errors import SceneError
from .model import BOUNDS, SECTIONS, Scene
from .modes import mode_of

BUILTIN = ("paper", "quick", "fluxlaw", "rigid")


def builtin_path(name: str) -> Path:
    return Path(str(resources.files("harness.scene") / "scenes" / f"{name}.toml"))


MAX_TOML_BYTES = 1_000_000   # a scene or machine profile is a few kB; anything larger is not one


def read_toml(path: Path, label: str, field: str) -> dict:
    """The table in TOML file `path`, or SceneError (exit 2) naming `label` and why: not a
    regular file (a directory, a device such as /dev/zero, a FIFO), larger than
    MAX_TOML_BYTES, not UTF-8 (a UTF-8 byte-order mark is accepted), malformed, or nested
    too deeply to parse."""
    def bad(why):
        return SceneError(f"{label}: {why}", field=field, value=str(path))
    try:
        st = path.stat()
    except OSError as exc:
        raise bad(f"cannot read it ({exc.strerror})") from None
    import stat
    if stat.S_ISDIR(st.st_mode):
        raise bad("is a directory, not a TOML file")
    if not stat.S_ISREG(st.st_mode):
        raise bad("is not a regular file (a device, FIFO or socket); give a TOML file")
    if st.st_size > MAX_TOML_BYTES:
        raise bad(f"is {st.st_size} bytes, over the {MAX_TOML_BYTES}-byte limit of a TOML input")
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_TOML_BYTES + 1)
    except OSError as exc:
        raise bad(f"cannot read it ({exc.strerror})") from None
    if len(data) > MAX_TOML_BYTES:
        raise bad(f"grew over the {MAX_TOML_BYTES}-byte limit of a TOML input while read")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise bad(f"is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise bad(f"malformed TOML: {exc}") from None
    except RecursionError:
        raise bad("nested too deeply to parse (arrays or tables inside one another)") from None


def read_raw(ref: str | Path) -> tuple[str, dict]:
    """Return (scene name, raw table) for a built-in name or a path."""
    ref = str(ref)
    if ref.strip() == "":
        raise SceneError(f"scene {ref!r}: empty; give a built-in name ({', '.join(BUILTIN)}) "
                         "or a TOML file", field="scene", value=ref)
    if ref in BUILTIN:
        path = builtin_path(ref)
    else:
        path = Path(ref)
        if not path.exists():
            raise SceneError(f"scene '{ref}': no such file (built-in scenes: "
                             f"{', '.join(BUILTIN)})", field="scene", value=ref)
        if path.is_dir():
            raise SceneError(f"scene '{ref}' is a directory, not a TOML file",
                             field="scene", value=ref)
    raw = read_toml(path, f"scene file {path}", "scene")
    name = raw.pop("name", path.stem)
    if not isinstance(name, str):
        raise SceneError(f"name = {name!r}: must be a string", field="name", value=name)
    return name, raw


def parse_override(text: str) -> tuple[str, str, object]:
    """'section.key=value' -> (section, key, value); the value is read as a TOML value,
    and as a bare string if that fails (so --set contact.inertia=sphere works)."""
    if "=" not in text:
        raise SceneError(f"--set {text!r}: expected section.key=value", field="--set", value=text)
    key, val = text.split("=", 1)
    parts = key.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise SceneError(f"--set {text!r}: the key must be section.key (e.g. wind.u_star)",
                         field="--set", value=text)
    try:
        value = tomllib.loads(f"v = {val.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = val.strip()
    except RecursionError:
        shown = text if len(text) <= 60 else text[:40] + f"... ({len(text)} characters)"
        raise SceneError(f"--set {shown!r}: the value is nested too deeply to parse",
                         field="--set", value=text) from None
    return parts[0], parts[1], value


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _check_value(path: str, value, f) -> object:
    """Validate one value against a field's rule and type; return it converted."""
    rule = f.metadata["rule"]
    unit = f.metadata["unit"]
    if rule == "bool":
        if not isinstance(value, bool):
            raise SceneError(f"{path} = {value!r}: must be true or false", path, value)
        return value
    if rule == "choice":
        if value not in f.metadata["choices"]:
            raise SceneError(f"{path} = {value!r}: must be one of "
                             f"{', '.join(map(repr, f.metadata['choices']))}", path, value)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"{path} = {value!r}: must be a number ({unit})", path, value)
    if rule.startswith("int"):
        if isinstance(value, float):
            if not value.is_integer():
                raise SceneError(f"{path} = {value!r}: must be a whole number", path, value)
            value = int(value)
    else:
        value = float(value)
    if not math.isfinite(value):
        raise SceneError(f"{path} = {value!r}: must be finite", path, value)
    bad = {
        "positive": value <= 0, "int_positive": value <= 0,
        "nonneg": value < 0, "int_nonneg": value < 0,
        "fraction": not 0 < value < 1, "unit_interval": not 0 <= value <= 1,
        "any_float": False,
    }[rule]
    if not bad and path in BOUNDS:
        lo, hi, why = BOUNDS[path]
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            span = (f"between {lo:g} and {hi:g}" if lo is not None and hi is not None else
                    f">= {lo:g}" if lo is not None else f"<= {hi:g}")
            shown = "" if unit in ("1", "-") else f" {unit}"
            raise SceneError(f"{path} = {value!r}: must be {span}{shown} ({why})", path, value)
    if bad:
        words = {"positive": "> 0", "int_positive": "a whole number > 0",
                 "nonneg": ">= 0", "int_nonneg": "a whole number >= 0",
                 "fraction": "strictly between 0 and 1", "unit_interval": "between 0 and 1"}
        raise SceneError(f"{path} = {value!r}: must be {words[rule]} ({unit})", path, value)
    return value


def build(name: str, raw: dict, overrides: list[str] = ()) -> Scene:
    """Validate a raw table (plus overrides) into a resolved Scene."""
    raw = {k: dict(v) if isinstance(v, dict) else v for k, v in raw.items()}
    for text in overrides:
        sec, key, value = parse_override(text)
        if sec not in SECTIONS:
            raise SceneError(f"--set {text!r}: unknown section '{sec}'"
                             f"{_suggest(sec, SECTIONS)}", f"{sec}.{key}", value)
        raw.setdefault(sec, {})
        if not isinstance(raw[sec], dict):
            raise SceneError(f"[{sec}] must be a table", sec, raw[sec])
        raw[sec][key] = value
    given: dict[str, set] = {}
    sections = {}
    for sec, table in raw.items():
        if sec not in SECTIONS:
            raise SceneError(f"unknown section [{sec}]{_suggest(sec, SECTIONS)}; sections are "
                             f"{', '.join(SECTIONS)}", sec, None)
        if not isinstance(table, dict):
            raise SceneError(f"'{sec}' must be a table ([{sec}]), got {table!r}", sec, table)
    for sec, cls in SECTIONS.items():
        table = raw.get(sec, {})
        known = {f.name: f for f in fields(cls)}
        kwargs = {}
        for key, value in table.items():
            path = f"{sec}.{key}"
            if key not in known:
                raise SceneError(f"unknown key '{path}'{_suggest(key, known)}; keys of [{sec}]"
                                 f" are {', '.join(known)}", path, value)
            kwargs[key] = _check_value(path, value, known[key])
        given[sec] = set(kwargs)
        sections[sec] = cls(**kwargs)
    return resolve(Scene(name=name, **sections), given)


def resolve(scene: Scene, given: dict[str, set]) -> Scene:
    """Fill derived defaults and check the rules that tie keys together."""
    s, b, c, f, w, dom = scene.sand, scene.bed, scene.contact, scene.fluid, scene.wind, scene.domain
    d = s.diameter
    if b.launch_grains is None:   # the seeded start: on in the concurrent mode only
        b = replace(b, launch_grains=mode_of(scene).launch_grains)
    if w.roughness_length is None:
        w = replace(w, roughness_length=d / 30.0)
    if f.roughness_height is None:
        f = replace(f, roughness_height=d)
    # bed: grains and depth, or width and depth
    area = math.pi / 4.0 * d * d
    if "width" in given["bed"] and "grains" in given["bed"]:
        # accepted only as a resolved scene writes them: width derived from grains
        derived = b.grains * area / (b.packing_fraction * b.depth) if b.grains else 0.0
        if not math.isclose(b.width, derived, rel_tol=1e-9, abs_tol=1e-15):
            raise SceneError(f"bed.grains = {b.grains} and bed.width = {b.width}: give one of"
                             " them (the other follows from depth and packing_fraction)",
                             "bed.width", b.width)
    elif "width" in given["bed"]:
        grains = b.width * b.depth * b.packing_fraction / area
        if not grains >= 0.5:     # a width that holds no grain is not a wind-only scene
            raise SceneError(f"bed.width = {b.width:.4g} m holds {grains:.3g} grains at "
                             f"bed.depth = {b.depth} m: give bed.grains = 0 for a wind-only "
                             "run, or a slab at least 3 grain diameters wide", "bed.width",
                             b.width)
        if grains > 2_000_000:    # (the bound of bed.grains; 1e300 m overflowed int())
            raise SceneError(f"bed.width = {b.width:.4g} m holds {grains:.3g} grains, more "
                             "than bed.grains may (2e6)", "bed.width", b.width)
        b = replace(b, grains=int(round(grains)))
    elif b.grains:
        b = replace(b, width=b.grains * area / (b.packing_fraction * b.depth))
    else:
        b = replace(b, width=0.0)
    if b.depth >= dom.height:
        raise SceneError(f"bed.depth = {b.depth} m: the bed must be shallower than "
                         f"domain.height = {dom.height} m", "bed.depth", b.depth)
    if b.grains:
        dmax = d * (1.0 + s.polydispersity)
        if b.width < 3.0 * dmax:
            raise SceneError(f"bed.width = {b.width:.4g} m: the periodic bed must be at least "
                             f"3 largest grain diameters wide ({3 * dmax:.4g} m); use more "
                             "grains or a shallower bed", "bed.width", b.width)
        if b.depth < dmax:
            raise SceneError(f"bed.depth = {b.depth} m: must be at least one grain diameter "
                             f"({dmax} m)", "bed.depth", b.depth)
    if s.polydispersity >= 1.0:
        raise SceneError(f"sand.polydispersity = {s.polydispersity}: must be < 1",
                         "sand.polydispersity", s.polydispersity)
    # fluid grid
    if f.first_cell_height * f.cells > dom.height:
        raise SceneError(f"fluid.first_cell_height = {f.first_cell_height} m: {f.cells} cells "
                         f"of that height exceed domain.height = {dom.height} m (the grading "
                         "must expand upward)", "fluid.first_cell_height", f.first_cell_height)
    if f.bed_cells is None:
        f = replace(f, bed_cells=max(1, int(round(b.depth / f.first_cell_height)))
                    if b.grains else 0)
    elif f.bed_cells == 0 and b.grains:
        raise SceneError("fluid.bed_cells = 0 with grains: the column must reach the bed floor",
                         "fluid.bed_cells", 0)
    if not b.grains:
        f = replace(f, bed_cells=0)
    if "target_overlap" in given["contact"]:
        from ..physics.contact import inertial_mass_kg, stiffness_for_overlap
        m_eff = 0.5 * inertial_mass_kg(d, s.density, scene.air.density)
        kn = stiffness_for_overlap(c.target_overlap * d, c.impact_speed, m_eff)
        if "stiffness" in given["contact"] and not math.isclose(c.stiffness, kn, rel_tol=1e-9):
            raise SceneError("contact.stiffness and contact.target_overlap: give one of them",
                             "contact.target_overlap", c.target_overlap)
        c = replace(c, stiffness=kn)
    if scene.coupling.relaxation > 2.0:
        raise SceneError(f"coupling.relaxation = {scene.coupling.relaxation}: must be <= 2",
                         "coupling.relaxation", scene.coupling.relaxation)
    if b.grains and b.launch_grains is not None and b.launch_grains > b.grains:
        raise SceneError(f"bed.launch_grains = {b.launch_grains}: more than the bed's "
                         f"{b.grains} grains", "bed.launch_grains", b.launch_grains)
    mode_of(scene).check(scene)
    if s.density <= scene.air.density:
        raise SceneError(f"sand.density = {s.density}: must exceed air.density "
                         f"({scene.air.density}) or grains float", "sand.density", s.density)
    scene = replace(scene, wind=w, fluid=f, bed=b, contact=c)
    if b.grains:
        check_time_step(scene)
    return scene


def check_time_step(scene: Scene) -> None:
    """Refuse a DEM step above the stable limit unless dem.allow_unstable."""
    from .derived import contact_parameters
    cp = contact_parameters(scene)
    if cp.time_step_s > cp.critical_time_step_s and not scene.dem.allow_unstable:
        key = "dem.time_step" if scene.dem.time_step is not None else "dem.steps_per_contact"
        val = scene.dem.time_step if scene.dem.time_step is not None else scene.dem.steps_per_contact
        raise SceneError(
            f"{key} = {val}: DEM step {cp.time_step_s:.3g} s exceeds the stable limit "
            f"{cp.critical_time_step_s:.3g} s (contact time {cp.contact_time_s:.3g} s, "
            f"k_n = {cp.kn_n_per_m:.4g} N/m): need at least "
            f"{cp.contact_time_s / cp.critical_time_step_s:.2f} steps per contact; "
            "set dem.allow_unstable = true to run it anyway", key, val)


def load(ref: str | Path, overrides: list[str] = ()) -> Scene:
    name, raw = read_raw(ref)
    return build(name, raw, overrides)


def dumps(scene: Scene) -> str:
    """The resolved scene as TOML (every default filled in)."""
    import tomli_w
    return tomli_w.dumps(scene.to_dict())
