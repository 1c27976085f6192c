"""Property-based: random scene files and random --set values fed to `sandflow check`
(issue 20). Whatever the input, the answer is exit 0 (valid) or 2 (refused, naming what
and why): never a traceback, never more than a second, and --json stays strict JSON.
Hypothesis draws the cases (a fixed seed, so a failure repeats; its report shows the
smallest failing input)."""
from __future__ import annotations

import io
import json
import time
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import fields

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, seed, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from harness.cli import main  # noqa: E402
from harness.scene.model import SECTIONS  # noqa: E402

KEYS = [f"{sec}.{f.name}" for sec, cls in SECTIONS.items() for f in fields(cls)]
# TOML literals of every kind a user might type, good and bad
NUMBERS = st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True))
LITERALS = st.one_of(
    NUMBERS.map(lambda v: repr(v).replace("inf", "inf").replace("nan", "nan")),
    st.booleans().map(lambda b: "true" if b else "false"),
    st.text(alphabet="abcxyz_-. ", max_size=12).map(lambda t: json.dumps(t)),
    st.lists(st.integers(-5, 5), max_size=3).map(lambda v: json.dumps(v)),
    st.text(max_size=20),            # anything at all, unquoted
)


def _check(argv):
    out, err = io.StringIO(), io.StringIO()
    t0 = time.monotonic()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue(), time.monotonic() - t0


@pytest.fixture(scope="module", autouse=True)
def _warm():
    """The first call imports what check needs; time the answers, not the imports."""
    _check(["check", "quick", "--json"])


def _strict(text):
    json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(AssertionError(c)))


@seed(20261216)
@settings(max_examples=150, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(KEYS), LITERALS), min_size=1, max_size=4))
def test_random_set_values_are_answered_0_or_2(pairs):
    argv = ["check", "quick", "--json"]
    for key, lit in pairs:
        argv += ["--set", f"{key}={lit}"]
    rc, out, err, spent = _check(argv)
    assert rc in (0, 2), (argv, rc, err[-1500:])
    assert "Traceback" not in err, (argv, err[-1500:])
    assert spent < 1.0, (argv, spent)
    if rc == 0:
        _strict(out)


@seed(20261216)
@settings(max_examples=100, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(st.dictionaries(st.sampled_from(KEYS), LITERALS, max_size=5),
       st.binary(max_size=40), st.booleans())
def test_random_scene_files_are_answered_0_or_2(tmp_path, table, junk, with_junk):
    lines, sections = [], {}
    for key, lit in table.items():
        sec, name = key.split(".", 1)
        sections.setdefault(sec, []).append(f"{name} = {lit}")
    for sec, body in sections.items():
        lines += [f"[{sec}]", *body]
    data = "\n".join(lines).encode("utf-8", "surrogatepass") + (junk if with_junk else b"")
    path = tmp_path / "scene.toml"
    path.write_bytes(data)
    rc, out, err, spent = _check(["check", str(path), "--json"])
    assert rc in (0, 2), (data, rc, err[-1500:])
    assert "Traceback" not in err, (data, err[-1500:])
    assert spent < 1.0, (data, spent)
    if rc == 0:
        _strict(out)
