"""Tests of generator.model: loading and validating model files, and `spacegen check`.

Every bad input must give a ModelError (never another exception) whose lines
name the file, the item (body, joint, parameter or the model) and the field,
and say what is wrong.  The property tests at the end mutate the bundled
models at random and check exactly that, plus that whatever still loads can be
evaluated to finite numbers.
"""

from __future__ import annotations

import copy
import math
import re
import subprocess
import sys
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from generator import algebra as A
from generator import reference
from generator.cli import main
from generator.errors import ModelError, SpacegenError
from generator.model import (
    BUNDLED_MODELS,
    C_KEYWORDS,
    MAX_NAME,
    Body,
    Joint,
    Model,
    bundled_model_path,
    load_model,
    load_model_text,
    model_from_dict,
)
from tests.conftest import DATA

SPACEGEN = Path(sys.executable).with_name("spacegen")


# ----------------------------------------------------------------- helpers

def _toml_str(s: str) -> str:
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(v) -> str:
    """v as an inline TOML value (bool, int, float incl. inf/nan, str, list, table)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_str(k)} = {toml_value(x)}" for k, x in v.items()) + " }" \
            if v else "{}"
    raise TypeError(type(v))


def dumps(d: dict) -> str:
    """A model dict as TOML: plain keys, then [parameters], then [[body]] tables."""
    lines, tables = [], []
    for k, v in d.items():
        if k == "parameters" and isinstance(v, dict):
            tables.append((k, v))
        elif k == "body" and isinstance(v, list) and v and all(isinstance(b, dict) for b in v):
            tables.append((k, v))
        else:
            lines.append(f"{_toml_str(k)} = {toml_value(v)}")
    for k, v in tables:
        if k == "parameters":
            lines.append("[parameters]")
            lines += [f"{_toml_str(pk)} = {toml_value(pv)}" for pk, pv in v.items()]
        else:
            for b in v:
                lines.append("[[body]]")
                lines += [f"{_toml_str(bk)} = {toml_value(bv)}" for bk, bv in b.items()]
    return "\n".join(lines) + "\n"


def body(name, parent=None, joints=None, **kw):
    b = {"name": name}
    if parent is not None:
        b["parent"] = parent
        b["xyz"] = kw.pop("xyz", [0.0, 0.0, 0.0])
        b["rpy"] = kw.pop("rpy", [0.0, 0.0, 0.0])
        b["joints"] = joints if joints is not None else [
            {"name": f"q_{name}", "type": "revolute", "axis": "z"}]
    b["mass"] = kw.pop("mass", 1.0)
    b["com"] = kw.pop("com", [0.0, 0.0, 0.0])
    b["inertia"] = kw.pop("inertia", [1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    b.update(kw)
    return b


def two_link() -> dict:
    """The bundled two_link model as a dict (a fresh copy)."""
    return tomllib.loads(bundled_model_path("two_link").read_text(encoding="utf-8"))


def write(tmp_path: Path, content, name: str = "bad.toml") -> Path:
    p = tmp_path / name
    if isinstance(content, dict):
        content = dumps(content)
    if isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content, encoding="utf-8")
    return p


def problems(tmp_path: Path, content, name: str = "bad.toml") -> list[str]:
    """The ModelError lines for a model file (the test fails if it loads)."""
    path = write(tmp_path, content, name)
    with pytest.raises(ModelError) as info:
        load_model(path)
    e = info.value
    assert isinstance(e, SpacegenError)
    assert e.problems and str(e) == "\n".join(e.problems)
    for line in e.problems:
        assert line.startswith(f"{path}: "), line
        assert "np.float64" not in line and "Traceback" not in line, line
    return e.problems


def assert_problem(lines: list[str], *fragments: str) -> str:
    """The one line that holds every fragment (fails, showing all lines, if none does)."""
    hits = [ln for ln in lines if all(f in ln for f in fragments)]
    assert hits, f"no line with {fragments!r} in:\n" + "\n".join(lines)
    return hits[0]


# ----------------------------------------------------------------- bundled models

def test_gymnast_facts():
    m = load_model("gymnast")
    assert m.name == "gymnast"
    assert len(m.bodies) == 14
    assert m.nq == 29 and len(m.coordinates) == 29 and len(set(m.coordinates)) == 29
    assert [j.index for j in m.joints] == list(range(29))
    assert m.bodies[0].name == "trunk" and m.bodies[0].parent is None and m.bodies[0].joints == ()
    assert math.isclose(sum(b.mass for b in m.bodies), 73.0, rel_tol=0, abs_tol=1e-9)
    res = reference.evaluate(m, reference.State.neutral(m))
    assert abs(res.mass - 73.0) <= 1e-9
    assert m.gravity == (0.0, 0.0, -9.81)
    for i, b in enumerate(m.bodies[1:], start=1):
        assert m.bodies[m.parent_index[i]].name == b.parent
        assert m.parent_index[i] < i


def test_default_model_is_gymnast():
    assert load_model().name == "gymnast"
    assert load_model(None).bodies == load_model("gymnast").bodies


def test_two_link_facts():
    m = load_model("two_link")
    assert [b.name for b in m.bodies] == ["link1", "link2"]
    for b in m.bodies:
        assert b.mass == 10.0
        assert b.com == (1.0, 0.0, 0.0)
        assert b.inertia == (1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    link2 = m.bodies[1]
    assert link2.parent == "link1" and m.parent_index == (-1, 0)
    assert link2.xyz == (0.0, 0.0, 0.0) and link2.rpy == (0.0, 0.0, 0.0)
    assert link2.joints == (Joint("q1", "revolute", (0.0, 0.0, 1.0), 0),)
    assert m.coordinates == ("q1",) and m.parameters == ()


def test_bundled_file_path_loads_like_name(tmp_path):
    for name in BUNDLED_MODELS:
        text = bundled_model_path(name).read_text(encoding="utf-8")
        by_path = load_model(write(tmp_path, text, f"{name}.toml"))
        by_name = load_model(name)
        assert by_path.bodies == by_name.bodies and by_path.sha256 == by_name.sha256
        assert by_path.source == str(tmp_path / f"{name}.toml")


def test_parameters_in_vector_entries(tmp_path):
    d = {
        "name": "pendulum",
        "gravity": [0.0, 0.0, "g"],
        "parameters": {"l_com": 0.25, "m_arm": 2.0, "g": -9.81, "l_arm": 0.5, "ax": 1.0},
        "body": [
            body("base", mass=5.0),
            body("arm", "base", joints=[{"name": "q", "type": "revolute", "axis": [0, "ax", 0]}],
                 xyz=[0, 0, "l_arm"], mass="m_arm", com=[0, 0, "l_com"],
                 inertia=[0.1, 0.1, 0.01, 0, 0, 0]),
        ],
    }
    m = load_model(write(tmp_path, d, "pendulum.toml"))
    arm = m.bodies[1]
    assert m.parameter_names == ("l_com", "m_arm", "g", "l_arm", "ax")
    assert arm.com == (0.0, 0.0, "l_com") and arm.mass == "m_arm" and arm.xyz == (0.0, 0.0, "l_arm")
    assert arm.joints[0].axis == (0.0, "ax", 0.0)
    value = m.resolver()
    assert [value(v) for v in arm.com] == [0.0, 0.0, 0.25]
    assert value(arm.mass) == 2.0 and value(m.gravity[2]) == -9.81 and value(1.5) == 1.5
    value = m.resolver([0.3, 4.0, -1.0, 0.6, 2.0])
    assert [value(v) for v in arm.com] == [0.0, 0.0, 0.3] and value(arm.mass) == 4.0
    np.testing.assert_array_equal(m.default_parameters(), [0.25, 2.0, -9.81, 0.5, 1.0])
    res = reference.evaluate(m, reference.State.neutral(m))
    assert res.mass == pytest.approx(7.0)
    # whole-body centre of mass: 2 kg at z = 0.5 + 0.25
    np.testing.assert_allclose(res.com, [0.0, 0.0, 2.0 * 0.75 / 7.0], atol=1e-12)


def test_model_from_dict_and_text_agree():
    d = two_link()
    a = model_from_dict(d, "x.toml")
    b = load_model_text(dumps(d), "x.toml")
    assert a.bodies == b.bodies and a.name == b.name and a.gravity == b.gravity
    assert isinstance(a, Model) and all(isinstance(x, Body) for x in a.bodies)


def test_model_is_immutable():
    m = load_model("two_link")
    with pytest.raises(AttributeError):
        m.name = "other"  # type: ignore[misc]
    with pytest.raises(AttributeError):
        m.bodies[0].mass = 1.0  # type: ignore[misc]


def test_general_axis_is_normalised():
    d = two_link()
    d["body"][1]["joints"][0]["axis"] = [0.0, 3.0, 4.0]
    ax = model_from_dict(d).bodies[1].joints[0].axis
    assert ax == pytest.approx((0.0, 0.6, 0.8))
    d["body"][1]["joints"][0]["axis"] = [0.0, 0.0, 2.0]
    assert model_from_dict(d).bodies[1].joints[0].axis == (0.0, 0.0, 1.0)
    d["body"][1]["joints"][0]["axis"] = "-y"
    assert model_from_dict(d).bodies[1].joints[0].axis == (0.0, -1.0, 0.0)


def test_utf8_bom_and_crlf_are_accepted(tmp_path):
    text = bundled_model_path("two_link").read_text(encoding="utf-8").replace("\n", "\r\n")
    m = load_model(write(tmp_path, b"\xef\xbb\xbf" + text.encode("utf-8"), "bom.toml"))
    assert m.name == "two_link"


# ----------------------------------------------------------------- tree structure

def test_unknown_parent(tmp_path):
    d = two_link()
    d["body"][1]["parent"] = "lnk1"
    line = assert_problem(problems(tmp_path, d), "body #2 'link2'", "field 'parent'",
                          "unknown parent 'lnk1'")
    assert "did you mean 'link1'" in line


def test_parent_defined_after_child(tmp_path):
    d = {"name": "m", "body": [body("trunk"), body("hand", "arm"), body("arm", "trunk")]}
    lines = problems(tmp_path, d)
    assert_problem(lines, "body #2 'hand'", "field 'parent'", "'arm' is defined after its child")
    assert len(lines) == 1


def test_cycle_of_two_bodies(tmp_path):
    d = {"name": "m", "body": [body("trunk"), body("a", "b"), body("b", "a")]}
    assert_problem(problems(tmp_path, d), "body #2 'a'", "field 'parent'", "cycle: a -> b -> a")


def test_cycle_of_three_bodies(tmp_path):
    d = {"name": "m", "body": [body("trunk"), body("a", "c"), body("b", "a"), body("c", "b")]}
    assert_problem(problems(tmp_path, d), "body #2 'a'", "field 'parent'", "cycle: a -> c -> b -> a")


def test_body_is_its_own_parent(tmp_path):
    d = {"name": "m", "body": [body("trunk"), body("a", "a")]}
    assert_problem(problems(tmp_path, d), "body #2 'a'", "field 'parent'",
                   "cycle: body 'a' is its own parent")


def test_missing_parent_and_parent_not_a_string(tmp_path):
    d = two_link()
    del d["body"][1]["parent"]
    assert_problem(problems(tmp_path, d), "body #2 'link2'", "field 'parent'", "missing")
    d["body"][1]["parent"] = 1
    assert_problem(problems(tmp_path, d), "body #2 'link2'", "field 'parent'",
                   "must be a body name, got 1")


@pytest.mark.parametrize("field,value", [("parent", "link1"), ("xyz", [0, 0, 1]),
                                         ("rpy", [0, 0, 0]),
                                         ("joints", [{"name": "q0", "type": "revolute", "axis": "x"}]),
                                         ("joints", [])])
def test_trunk_has_no_parent_frame_or_joints(tmp_path, field, value):
    d = two_link()
    d["body"][0][field] = value
    assert_problem(problems(tmp_path, d), "body #1 'link1'", f"field '{field}'",
                   "the first body is the free-floating trunk")


def test_body_order_swapped(tmp_path):
    d = two_link()
    d["body"].reverse()
    lines = problems(tmp_path, d)
    assert_problem(lines, "body #1 'link2'", "field 'parent'", "free-floating trunk")
    assert_problem(lines, "body #2 'link1'", "field 'parent'", "missing")


# ----------------------------------------------------------------- duplicate names

def test_duplicate_body_names(tmp_path):
    d = {"name": "m", "body": [body("trunk"), body("arm", "trunk"), body("arm", "trunk",
                                                                        joints=[])]}
    assert_problem(problems(tmp_path, d), "body #3 'arm'", "field 'name'",
                   "duplicate body name 'arm'", "body #2 'arm'")


def test_duplicated_body(tmp_path):
    d = two_link()
    d["body"].append(copy.deepcopy(d["body"][1]))
    lines = problems(tmp_path, d)
    assert_problem(lines, "body #3 'link2'", "field 'name'", "duplicate body name 'link2'")
    assert_problem(lines, "body #3 'link2', joint #1 'q1'", "field 'name'", "duplicate joint name 'q1'")


def test_duplicate_joint_names_in_one_body_and_across_bodies(tmp_path):
    j = {"name": "q", "type": "revolute", "axis": "x"}
    d = {"name": "m", "body": [body("trunk"), body("a", "trunk", joints=[j, dict(j, axis="y")])]}
    assert_problem(problems(tmp_path, d), "body #2 'a', joint #2 'q'", "field 'name'",
                   "duplicate joint name 'q'", "joint #1")
    d = {"name": "m", "body": [body("trunk"), body("a", "trunk", joints=[j]),
                               body("b", "a", joints=[j])]}
    assert_problem(problems(tmp_path, d), "body #3 'b', joint #1 'q'", "field 'name'",
                   "duplicate joint name 'q'", "body #2 'a'")


def test_duplicate_parameter_names_are_a_model_error(tmp_path):
    text = dumps(two_link()) + "[parameters]\nlen = 1.0\nwidth = 2.0\nlen = 3.0\n"
    path = write(tmp_path, text)
    with pytest.raises(ModelError) as info:
        load_model(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: not valid TOML")
    assert "'len' is given twice" in msg and "line" in msg
    # the same through the command line: an error line, no traceback
    assert_problem(problems(tmp_path, text), "not valid TOML", "len")


def test_parameters_table_given_twice(tmp_path):
    text = "[parameters]\na = 1.0\n" + dumps(two_link()) + "[parameters]\nb = 2.0\n"
    assert_problem(problems(tmp_path, text), "not valid TOML", "'parameters' is given twice")


def test_joint_name_equal_to_parameter_name_is_an_error(tmp_path):
    # Decision: kept an error, so that a string in the file always means one thing.
    d = two_link()
    d["parameters"] = {"q1": 0.5}
    assert_problem(problems(tmp_path, d), "body #2 'link2', joint #1 'q1'", "field 'name'",
                   "joint name 'q1' is also a parameter name")


@pytest.mark.parametrize("kind", ["body", "joint", "parameter"])
def test_names_differing_only_in_case_are_duplicates(tmp_path, kind):
    # The generated header has #define <MODEL>_BODY_<NAME>, _Q_<NAME>, _P_<NAME> in upper case.
    d = two_link()
    if kind == "body":
        d["body"][1]["name"] = "LINK1"
        where, what = "body #2 'LINK1'", "body name 'LINK1' differs from 'link1'"
    elif kind == "joint":
        d["body"][1]["joints"].append({"name": "Q1", "type": "prismatic", "axis": "x"})
        where, what = "body #2 'link2', joint #2 'Q1'", "joint name 'Q1' differs from 'q1'"
    else:
        d["parameters"] = {"arm_len": 1.0, "ARM_LEN": 2.0}
        where, what = "parameter 'ARM_LEN'", "'ARM_LEN' differs from parameter 'arm_len'"
    assert_problem(problems(tmp_path, d), where, "field 'name'", what, "only in case")


# ----------------------------------------------------------------- names

BAD_IDENTIFIERS = ["2arm", "left-arm", "arm x", "", "bras_é", "ärm", "arm.x", "a\tb", "x$"]
KEYWORDS = ["int", "double", "restrict", "_Bool", "while", "main"]


def _with_name(kind: str, name):
    """two_link with the model, a body, a joint or a parameter named ``name``, and
    the (item, field) the problem is reported under."""
    d = two_link()
    if kind == "model":
        d["name"] = name
        return d, "model", "name"
    if kind == "body":
        d["body"][1]["name"] = name
        return d, "body #2", "name"
    if kind == "joint":
        d["body"][1]["joints"][0]["name"] = name
        return d, "body #2 'link2', joint #1", "name"
    d["parameters"] = {name: 1.0}
    return d, f"parameter '{name}'", "name"


@pytest.mark.parametrize("kind", ["model", "body", "joint", "parameter"])
@pytest.mark.parametrize("name", BAD_IDENTIFIERS)
def test_names_must_be_c_identifiers(tmp_path, kind, name):
    d, item, field = _with_name(kind, name)
    line = assert_problem(problems(tmp_path, d), item, f"field '{field}'", "is not a valid C identifier")
    if name.isprintable():
        assert f'"{name}"' in line  # shown as written, not \u-escaped
    else:
        assert "\\t" in line  # control characters are escaped


@pytest.mark.parametrize("kind", ["model", "body", "joint", "parameter"])
@pytest.mark.parametrize("name", KEYWORDS)
def test_names_must_not_be_c_keywords(tmp_path, kind, name):
    assert name in C_KEYWORDS
    d, item, field = _with_name(kind, name)
    assert_problem(problems(tmp_path, d), item, f"field '{field}'", f'"{name}" is a C keyword')


@pytest.mark.parametrize("kind", ["model", "body", "joint", "parameter"])
@pytest.mark.parametrize("name", ["__x", "_Arm"])
def test_names_reserved_in_c(tmp_path, kind, name):
    d, item, field = _with_name(kind, name)
    assert_problem(problems(tmp_path, d), item, f"field '{field}'", "is reserved in C")


@pytest.mark.parametrize("kind", ["model", "body", "joint", "parameter"])
def test_names_too_long(tmp_path, kind):
    from generator.model import MAX_MODEL_NAME

    limit = MAX_MODEL_NAME if kind == "model" else MAX_NAME   # the model name prefixes identifiers
    d, item, field = _with_name(kind, "a" * (limit + 1))
    assert_problem(problems(tmp_path, d), item, f"field '{field}'", f"longer than {limit}")
    if kind == "model":
        d, *_ = _with_name(kind, "a" * limit)
        model_from_dict(d)  # the limit itself is fine


@pytest.mark.parametrize("kind, infix", [("body", "BODY"), ("joint", "Q"), ("parameter", "P")])
def test_header_macros_fit_c99(tmp_path, kind, infix):
    """<MODEL>_<INFIX>_<NAME> must stay within C99's 63 significant characters."""
    room = MAX_NAME - len(f"TWO_LINK_{infix}_")
    d, *_ = _with_name(kind, "b" * room)
    model_from_dict(d)
    name = "b" * (room + 1)
    d, item, field = _with_name(kind, name)
    item = {"body": f"body #2 '{name}'", "joint": f"body #2 'link2', joint #1 '{name}'"}.get(kind, item)
    assert_problem(problems(tmp_path, d), item, f"field '{field}'",
                   f"header macro TWO_LINK_{infix}_{name.upper()} 64 characters long")


@pytest.mark.parametrize("kind", ["model", "body", "joint"])
@pytest.mark.parametrize("value,shown", [(5, "5"), (True, "true"), (["a"], '["a"]'), ({"a": 1}, "{ a = 1 }")])
def test_names_must_be_strings(tmp_path, kind, value, shown):
    d, item, field = _with_name(kind, value)
    assert_problem(problems(tmp_path, d), item, f"field '{field}'", f"must be a string, got {shown}")


def test_missing_names(tmp_path):
    d = two_link()
    del d["name"]
    del d["body"][1]["name"]
    del d["body"][1]["joints"][0]["name"]
    lines = problems(tmp_path, d)
    assert_problem(lines, "model", "field 'name'", "missing")
    assert_problem(lines, "body #2", "field 'name'", "missing")
    assert_problem(lines, "body #2, joint #1", "field 'name'", "missing")


def test_valid_unusual_names_load():
    d = two_link()
    d["name"] = "robot_2b"   # a model name also has casadi's rules (test_model_names_that_cannot_...)
    d["body"][1]["name"] = "Link_2b"
    d["body"][1]["joints"][0]["name"] = "_q1"
    d["parameters"] = {"p_": 1.0}
    assert model_from_dict(d).name == "robot_2b"


# ----------------------------------------------------------------- keys and types

@pytest.mark.parametrize("where,typo,meant", [
    ("top", "gravty", "gravity"), ("top", "bodys", "body"), ("top", "parameter", "parameters"),
    ("body", "masss", "mass"), ("body", "inertias", "inertia"), ("body", "parnet", "parent"),
    ("joint", "axs", "axis"), ("joint", "typ", "type"),
])
def test_unknown_keys_with_suggestion(tmp_path, where, typo, meant):
    d = two_link()
    if where == "top":
        d[typo] = 1.0
        item = "model"
    elif where == "body":
        d["body"][1][typo] = 1.0
        item = "body #2 'link2'"
    else:
        d["body"][1]["joints"][0][typo] = "x"
        item = "body #2 'link2', joint #1 'q1'"
    line = assert_problem(problems(tmp_path, d), item, f"field '{typo}'", "unknown key",
                          f"did you mean '{meant}'?")
    assert "allowed:" in line


def test_unknown_key_without_close_match(tmp_path):
    d = two_link()
    d["body"][0]["colour"] = "red"
    line = assert_problem(problems(tmp_path, d), "body #1 'link1'", "field 'colour'", "unknown key")
    assert "did you mean" not in line


@pytest.mark.parametrize("field,value,expect", [
    ("mass", [10.0], "must be a number or a parameter name, got [10.0]"),
    ("mass", True, "must be a number or a parameter name, got true"),
    ("mass", {"value": 1}, "must be a number or a parameter name, got { value = 1 }"),
    ("com", "1 0 0", 'must be a list of 3 numbers, got "1 0 0"'),
    ("com", 1.0, "must be a list of 3 numbers, got 1.0"),
    ("com", [1.0, 0.0], "must have 3 entries, got 2"),
    ("com", [1.0, 0.0, 0.0, 0.0], "must have 3 entries, got 4"),
    ("inertia", [1.0, 1.0, 1.0, 0.0, 0.0], "must have 6 entries, got 5"),
    ("inertia", [], "must have 6 entries, got 0"),
    ("xyz", {"x": 0}, "must be a list of 3 numbers, got { x = 0 }"),
    ("rpy", [0.0, 0.0], "must have 3 entries, got 2"),
    ("joints", {"name": "q1", "type": "revolute", "axis": "z"}, "must be an array of tables"),
    ("joints", "q1", "must be an array of tables"),
])
def test_wrong_types_and_lengths(tmp_path, field, value, expect):
    d = two_link()
    d["body"][1][field] = value
    assert_problem(problems(tmp_path, d), "body #2 'link2'", f"field '{field}'", expect)


@pytest.mark.parametrize("field,index,value,expect", [
    ("com", 1, False, "must be a number or a parameter name, got false"),
    ("inertia", 0, [1.0], "must be a number or a parameter name, got [1.0]"),
    ("xyz", 2, {"a": 1}, "must be a number or a parameter name"),
])
def test_wrong_types_of_entries(tmp_path, field, index, value, expect):
    d = two_link()
    d["body"][1][field][index] = value
    assert_problem(problems(tmp_path, d), "body #2 'link2'", f"field '{field}[{index}]'", expect)


def test_bool_where_a_number_is_expected_everywhere(tmp_path):
    d = two_link()
    d["gravity"] = [0.0, True, -9.81]
    d["parameters"] = {"k": False}
    d["body"][0]["mass"] = True
    lines = problems(tmp_path, d)
    assert_problem(lines, "model", "field 'gravity[1]'", "got true")
    assert_problem(lines, "parameter 'k'", "field 'value'", "must be a number, got false")
    assert_problem(lines, "body #1 'link1'", "field 'mass'", "got true")


def test_datetime_values(tmp_path):
    text = BASE_TEXTS["two_link"].replace("mass = 10.0", "mass = 1979-05-27", 1)
    assert "1979" in text
    assert_problem(problems(tmp_path, text), "body #1 'link1'", "field 'mass'",
                   "must be a number or a parameter name, got 1979-05-27")


@pytest.mark.parametrize("value,expect", [
    (9.81, "must be a list of 3 numbers, got 9.81"),
    ([0.0, -9.81], "must have 3 entries, got 2"),
    ("down", 'must be a list of 3 numbers, got "down"'),
])
def test_gravity_types(tmp_path, value, expect):
    d = two_link()
    d["gravity"] = value
    assert_problem(problems(tmp_path, d), "model", "field 'gravity'", expect)


def test_gravity_defaults_to_minus_z():
    d = two_link()
    del d["gravity"]
    assert model_from_dict(d).gravity == (0.0, 0.0, -9.81)


def test_parameters_not_a_table(tmp_path):
    d = two_link()
    d["parameters"] = [1.0, 2.0]
    assert_problem(problems(tmp_path, d), "model", "field 'parameters'", "must be a table")
    d["parameters"] = {"a": {"b": 1}}
    assert_problem(problems(tmp_path, d), "parameter 'a'", "field 'value'", "must be a number, got { b = 1 }")
    d["parameters"] = {"a": "1.5"}
    assert_problem(problems(tmp_path, d), "parameter 'a'", "field 'value'", 'must be a number, got "1.5"')


@pytest.mark.parametrize("value", [3, "link", [1, 2], [{"name": "a"}, 5]])
def test_body_not_an_array_of_tables(tmp_path, value):
    d = two_link()
    d["body"] = value
    assert_problem(problems(tmp_path, d), "model", "field 'body'", "must be an array of tables")


def test_body_written_as_a_single_table(tmp_path):
    text = 'name = "m"\n[body]\nname = "trunk"\nmass = 1.0\ncom = [0, 0, 0]\ninertia = [1, 1, 1, 0, 0, 0]\n'
    assert_problem(problems(tmp_path, text), "model", "field 'body'", "must be an array of tables ([[body]])")


@pytest.mark.parametrize("joint,field,expect", [
    (5, None, "must be a table { name, type, axis }, got 5"),
    ({"name": "q1", "type": "hinge", "axis": "z"}, "type", 'must be one of revolute, prismatic, got "hinge"'),
    ({"name": "q1", "axis": "z"}, "type", "missing (one of revolute, prismatic)"),
    ({"name": "q1", "type": "revolute"}, "axis", "missing"),
    ({"name": "q1", "type": "revolute", "axis": "w"}, "axis", 'got "w"'),
    ({"name": "q1", "type": "revolute", "axis": 1}, "axis", "must be a list of 3 numbers, got 1"),
    ({"name": "q1", "type": "revolute", "axis": [1, 0]}, "axis", "must have 3 entries, got 2"),
    ({"name": "q1", "type": "revolute", "axis": [1, 0, "u"]}, "axis[2]", 'undefined parameter "u"'),
])
def test_bad_joints(tmp_path, joint, field, expect):
    d = two_link()
    d["body"][1]["joints"] = [joint]
    lines = problems(tmp_path, d)
    if field is None:
        assert_problem(lines, "body #2 'link2', joint #1", expect)
    else:
        assert_problem(lines, "body #2 'link2', joint #1", f"field '{field}'", expect)


@pytest.mark.parametrize("field", ["mass", "com", "inertia"])
def test_missing_body_fields(tmp_path, field):
    d = two_link()
    del d["body"][1][field]
    assert_problem(problems(tmp_path, d), "body #2 'link2'", f"field '{field}'", "missing")


def test_all_problems_are_reported_at_once(tmp_path):
    d = two_link()
    d["name"] = "2x"
    d["body"][0]["masss"] = 1.0
    d["body"][1]["com"] = [1.0]
    d["body"][1]["joints"][0]["axis"] = [0, 0, 0]
    lines = problems(tmp_path, d)
    assert len(lines) == 4
    assert_problem(lines, "model", "field 'name'")
    assert_problem(lines, "body #1 'link1'", "field 'masss'")
    assert_problem(lines, "body #2 'link2'", "field 'com'")
    assert_problem(lines, "joint #1 'q1'", "field 'axis'")


# ----------------------------------------------------------------- numbers

@pytest.mark.parametrize("literal,shown", [("inf", "inf"), ("-inf", "-inf"), ("nan", "nan"),
                                           ("+inf", "inf"), ("-nan", "nan")])
@pytest.mark.parametrize("field,old,new,where", [
    ("mass", "mass = 10.0", "mass = {}", "mass"),
    ("com", "com = [1.0, 0.0, 0.0]", "com = [1.0, {}, 0.0]", "com[1]"),
    ("inertia", "inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]", "inertia = [1.0, 1.0, 1.0, 0.0, {}, 0.0]",
     "inertia[4]"),
    ("xyz", "xyz = [0.0, 0.0, 0.0]", "xyz = [{}, 0.0, 0.0]", "xyz[0]"),
    ("rpy", "rpy = [0.0, 0.0, 0.0]", "rpy = [0.0, 0.0, {}]", "rpy[2]"),
])
def test_non_finite_numbers(tmp_path, literal, shown, field, old, new, where):
    text = bundled_model_path("two_link").read_text(encoding="utf-8")
    k = text.rfind(old)  # in link2
    text = text[:k] + new.format(literal) + text[k + len(old):]
    assert_problem(problems(tmp_path, text), "body #2 'link2'", f"field '{where}'",
                   f"must be finite, got {shown}")


def test_non_finite_gravity_parameter_and_axis(tmp_path):
    text = bundled_model_path("two_link").read_text(encoding="utf-8")
    text = text.replace("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, -inf]\n[parameters]\nk = nan")
    text = text.replace('axis = "z"', "axis = [0.0, nan, 1.0]")
    lines = problems(tmp_path, text)
    assert_problem(lines, "model", "field 'gravity[2]'", "must be finite, got -inf")
    assert_problem(lines, "parameter 'k'", "field 'value'", "must be finite, got nan")
    assert_problem(lines, "joint #1 'q1'", "field 'axis[1]'", "must be finite, got nan")


def test_integer_too_long_for_python(tmp_path):
    # tomllib raises a plain ValueError (not TOMLDecodeError) past 4300 digits
    text = BASE_TEXTS["two_link"].replace("mass = 10.0", "mass = " + "1" * 5000, 1)
    assert_problem(problems(tmp_path, text), "not valid TOML", "4300 digits")


@pytest.mark.parametrize("depth", [400, 100_000])
def test_deeply_nested_values(tmp_path, depth):
    text = BASE_TEXTS["two_link"].replace("mass = 10.0", "mass = " + "[" * depth + "]" * depth, 1)
    line = assert_problem(problems(tmp_path, text), "")
    assert ("field 'mass'" in line and len(line) < 400) or "nested too deeply" in line


def test_huge_integer_is_shown_short(tmp_path):
    d = two_link()
    d["body"][1]["mass"] = -(10 ** 400)
    line = assert_problem(problems(tmp_path, d), "body #2 'link2'", "field 'mass'", "is too large")
    assert len(line) < 300 and "about 400 digits" in line


@pytest.mark.parametrize("field,value", [("mass", 1e300), ("mass", 10 ** 400), ("com", [0, 0, 1e200]),
                                         ("xyz", [1e300, 0, 0]), ("rpy", [0, -1e13, 0])])
def test_numbers_too_large(tmp_path, field, value):
    d = two_link()
    d["body"][1][field] = value
    assert_problem(problems(tmp_path, d), "body #2 'link2'", f"field '{field}", "is too large")


def test_huge_axis_does_not_overflow(tmp_path):
    d = two_link()
    d["body"][1]["joints"][0]["axis"] = [1e200, 1e200, 0]
    assert_problem(problems(tmp_path, d), "joint #1 'q1'", "field 'axis[0]'", "is too large")


def test_numbers_of_wildly_different_scales(tmp_path):
    # Each field is in range, but a centre of mass 1e9 m from the body frame of a
    # body of inertia 1 makes the whole-body inertia singular in float arithmetic.
    d = two_link()
    d["body"][1]["com"] = [1e9, 0.0, 0.0]
    assert_problem(problems(tmp_path, d), "model", "not numerically positive definite")
    d["body"][1]["com"] = [1e5, 0.0, 0.0]  # large but fine
    model_from_dict(d)


@pytest.mark.parametrize("mass,shown", [(0.0, "0.0"), (-0.0, "-0.0"), (-1.0, "-1.0"), (0, "0.0"),
                                        (-5, "-5.0")])
def test_mass_must_be_positive(tmp_path, mass, shown):
    d = two_link()
    d["body"][1]["mass"] = mass
    assert_problem(problems(tmp_path, d), "body #2 'link2'", "field 'mass'",
                   f"must be positive, got {shown}")


def test_mass_parameter_with_negative_default(tmp_path):
    d = two_link()
    d["parameters"] = {"m2": -2.5}
    d["body"][1]["mass"] = "m2"
    assert_problem(problems(tmp_path, d), "body #2 'link2'", "field 'mass'",
                   "must be positive, got -2.5", "(parameter 'm2')")
    d["parameters"] = {"m2": 2.5}
    assert model_from_dict(d).bodies[1].mass == "m2"


def test_integers_are_numbers():
    d = two_link()
    d["body"][1]["mass"] = 3
    d["body"][1]["inertia"] = [1, 1, 1, 0, 0, 0]
    m = model_from_dict(d)
    assert m.bodies[1].mass == 3.0 and isinstance(m.bodies[1].mass, float)


@pytest.mark.parametrize("inertia,expect", [
    ([1.0, 1.0, -1.0, 0.0, 0.0, 0.0], "is not positive definite"),
    ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], "is not positive definite"),
    ([1.0, 1.0, 0.0, 0.0, 0.0, 0.0], "is not positive definite"),
    ([1.0, 1.0, 1.0, 2.0, 0.0, 0.0], "is not positive definite"),
    ([1.0, 1.0, 3.0, 0.0, 0.0, 0.0], "breaks the triangle inequality"),
    ([0.1, 0.1, 1.0, 0.0, 0.0, 0.0], "breaks the triangle inequality"),
])
def test_inertia_must_be_physical(tmp_path, inertia, expect):
    d = two_link()
    d["body"][1]["inertia"] = inertia
    assert_problem(problems(tmp_path, d), "body #2 'link2'", "field 'inertia'", expect)


def test_inertia_on_the_triangle_boundary_and_rotated_is_fine():
    d = two_link()
    d["body"][1]["inertia"] = [1.0, 1.0, 2.0, 0.0, 0.0, 0.0]  # a thin disc: a + b = c
    model_from_dict(d)
    d["body"][1]["inertia"] = [2.0, 2.0, 2.0, 0.5, 0.3, -0.2]
    model_from_dict(d)


def test_inertia_from_parameters_is_checked(tmp_path):
    d = two_link()
    d["parameters"] = {"izz": 5.0}
    d["body"][1]["inertia"] = [1.0, 1.0, "izz", 0.0, 0.0, 0.0]
    assert_problem(problems(tmp_path, d), "body #2 'link2'", "field 'inertia'", "triangle inequality")


def test_zero_axis_message_shows_plain_numbers(tmp_path):
    d = two_link()
    d["body"][1]["joints"][0]["axis"] = [0, 0.0, -0.0]
    line = assert_problem(problems(tmp_path, d), "body #2 'link2', joint #1 'q1'", "field 'axis'",
                          "is zero: [0.0, 0.0, -0.0]")
    assert "np." not in line and "float64" not in line


def test_zero_axis_through_a_parameter(tmp_path):
    d = two_link()
    d["parameters"] = {"u": 0.0}
    d["body"][1]["joints"][0]["axis"] = ["u", 0, 0]
    assert_problem(problems(tmp_path, d), "joint #1 'q1'", "field 'axis'",
                   "is zero (with the parameters' default values): [0.0, 0.0, 0.0]")


@pytest.mark.parametrize("field,value,where", [
    ("mass", "m2", "mass"), ("com", [0, "l", 0], "com[1]"), ("xyz", ["d", 0, 0], "xyz[0]"),
    ("inertia", [1, 1, 1, 0, 0, "ixz"], "inertia[5]"),
])
def test_undefined_parameter(tmp_path, field, value, where):
    d = two_link()
    d["parameters"] = {"m_2": 1.0}
    d["body"][1][field] = value
    name = value if isinstance(value, str) else next(x for x in value if isinstance(x, str))
    lines = problems(tmp_path, d)
    assert_problem(lines, "body #2 'link2'", f"field '{where}'", f'undefined parameter "{name}"')
    assert len(lines) == 1


def test_undefined_parameter_in_gravity(tmp_path):
    d = two_link()
    d["gravity"] = [0, 0, "g"]
    assert_problem(problems(tmp_path, d), "model", "field 'gravity[2]'", 'undefined parameter "g"')


# ----------------------------------------------------------------- files

def test_not_valid_toml(tmp_path):
    text = dumps(two_link()) + "mass = = 3\n"
    line = assert_problem(problems(tmp_path, text), "not valid TOML")
    assert "line" in line


@pytest.mark.parametrize("text", ["name = \n", "[[body]\n", "name = \"unterminated\n", "= 1\n",
                                  "\x00", "name = 'a' 'b'\n"])
def test_various_invalid_toml(tmp_path, text):
    assert_problem(problems(tmp_path, text), "not valid TOML")


def test_file_does_not_exist(tmp_path):
    path = tmp_path / "missing.toml"
    with pytest.raises(ModelError) as info:
        load_model(path)
    assert str(info.value).startswith(f"{path}: no such file")
    assert "two_link" in str(info.value)  # lists the bundled models
    with pytest.raises(ModelError, match="no such file"):
        load_model("no_such_bundled_model")


def test_folder_is_not_a_model(tmp_path):
    with pytest.raises(ModelError, match="is a folder"):
        load_model(tmp_path)


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n"])
def test_empty_file(tmp_path, text):
    assert_problem(problems(tmp_path, text), "the file is empty")


def test_no_bodies(tmp_path):
    assert_problem(problems(tmp_path, 'name = "m"\n'), "model", "field 'body'", "no [[body]] entries")
    assert_problem(problems(tmp_path, 'name = "m"\nbody = []\n'), "model", "field 'body'", "is empty")


def test_not_utf8(tmp_path):
    raw = dumps(two_link()).replace("two_link", "tw\xf6_link").encode("latin-1")
    path = write(tmp_path, raw)
    with pytest.raises(ModelError) as info:
        load_model(path)
    assert str(info.value).startswith(f"{path}: not a UTF-8 text file")
    assert "0xf6" in str(info.value)


def test_binary_file(tmp_path):
    with pytest.raises(ModelError):
        load_model(write(tmp_path, bytes(range(256))))


def test_model_from_dict_needs_a_table():
    with pytest.raises(ModelError, match="must be a TOML table"):
        model_from_dict([1, 2, 3], "x.toml")
    with pytest.raises(ModelError, match="x.toml: model, field 'name': missing"):
        model_from_dict({}, "x.toml")


def test_load_model_text_names_its_source():
    with pytest.raises(ModelError) as info:
        load_model_text('name = "m"\n', "some/where.toml")
    assert all(p.startswith("some/where.toml: ") for p in info.value.problems)


# ----------------------------------------------------------------- spacegen check

def test_check_default_model(capsys):
    assert main(["check"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert "model 'gymnast'" in out and "OK" in out
    assert "bodies: 14" in out
    assert "joint coordinates: 29" in out
    assert "parameters: 0" in out
    assert "total mass: 73 kg" in out
    assert "centre of mass:" in out
    assert "composite inertia" in out


def test_check_two_link_numbers(capsys):
    assert main(["check", "two_link"]) == 0
    out, _ = capsys.readouterr()
    assert "bodies: 2 (link1, link2)" in out
    assert "joint coordinates: 1 (q1)" in out
    assert "total mass: 20 kg" in out
    # both centres of mass at x = 1: the whole-body one too, and the composite
    # inertia about it is the sum of the two unit inertias
    assert "centre of mass: [1, 0, 0] m" in out
    rows = [ln for ln in out.splitlines() if ln.strip().startswith("[") and "m" not in ln]
    got = np.array([[float(x) for x in r.strip(" []").split(",")] for r in rows])
    np.testing.assert_allclose(got, 2.0 * np.eye(3), atol=1e-9)


def test_check_file_with_parameters(tmp_path, capsys):
    d = two_link()
    d["parameters"] = {"m2": 4.0}
    d["body"][1]["mass"] = "m2"
    assert main(["check", str(write(tmp_path, d, "p.toml"))]) == 0
    out, _ = capsys.readouterr()
    assert "parameters: 1 (m2 = 4)" in out and "total mass: 14 kg" in out


@pytest.mark.parametrize("content,expect", [
    ({"name": "m", "body": [body("trunk", masss=1.0)]}, "field 'masss': unknown key (did you mean 'mass'?)"),
    ("name = [\n", "not valid TOML"),
    ("", "the file is empty"),
    (b"name = \"\xff\"\n", "not a UTF-8 text file"),
    ({"name": "m", "body": [body("trunk"), body("a", "a")]}, "cycle"),
])
def test_check_bad_model(tmp_path, capsys, content, expect):
    path = write(tmp_path, content)
    assert main(["check", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert lines and all(ln.startswith(f"spacegen: error: {path}: ") for ln in lines), err
    assert expect in err


def test_check_missing_file(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nope.toml")]) == 2
    _, err = capsys.readouterr()
    assert "no such file" in err and "Traceback" not in err


def test_check_reports_every_problem(tmp_path, capsys):
    d = two_link()
    d["name"] = "int"
    d["body"][1]["mass"] = -1
    assert main(["check", str(write(tmp_path, d))]) == 2
    _, err = capsys.readouterr()
    assert len(err.splitlines()) == 2
    assert "field 'name'" in err and "field 'mass'" in err


def test_check_command_line_has_no_traceback(tmp_path):
    assert SPACEGEN.exists()
    path = write(tmp_path, {"name": "m", "body": [body("trunk", com="0 0 0")]})
    r = subprocess.run([str(SPACEGEN), "check", str(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert f"spacegen: error: {path}: body #1 'trunk', field 'com': must be a list of 3 numbers" in r.stderr
    assert r.stdout == ""


# ----------------------------------------------------------------- property tests

PARAMETRIC = {
    "name": "param_arm",
    "gravity": [0.0, "g_y", -9.81],
    "parameters": {"g_y": 0.0, "m_arm": 2.0, "l_com": 0.3, "ax": 1.0, "izz": 0.02},
    "body": [
        body("base", mass=5.0, com=[0.0, 0.0, 0.1]),
        body("arm", "base", joints=[{"name": "q_a", "type": "revolute", "axis": ["ax", 0.0, 0.0]},
                                    {"name": "q_b", "type": "prismatic", "axis": "-y"}],
             xyz=[0.0, 0.0, "l_com"], rpy=[0.1, 0.0, -0.2], mass="m_arm", com=[0.0, 0.0, "l_com"],
             inertia=[0.03, 0.03, "izz", 0.0, 0.0, 0.0]),
        body("tip", "arm", joints=[], mass=0.5, com=[0.0, 0.0, 0.0],
             inertia=[0.001, 0.001, 0.001, 0.0, 0.0, 0.0]),
    ],
}
BASE_TEXTS = {name: bundled_model_path(name).read_text(encoding="utf-8") for name in BUNDLED_MODELS}
BASE_TEXTS["param_arm"] = dumps(PARAMETRIC)
BASE_DICTS = {name: tomllib.loads(t) for name, t in BASE_TEXTS.items()}

NAMES = ["trunk", "link1", "link2", "head", "q1", "g_y", "m_arm", "l_com", "x", "z", "-y",
         "revolute", "prismatic", "int", "2arm", "", "mass", "é"]
KEYS = sorted({"name", "parent", "xyz", "rpy", "joints", "mass", "com", "inertia", "type", "axis",
               "gravity", "parameters", "body", "masss", "nme"})
floats = st.one_of(
    st.floats(-3.0, 3.0),
    st.sampled_from([0.0, -0.0, 1.0, -1.0, 1e-9, 1e-300, 5e-324, 1e12, 1e13, 1e300, 1.7e308,
                     math.inf, -math.inf, math.nan]),
    st.floats(allow_nan=True, allow_infinity=True),
)
ints = st.one_of(st.integers(-3, 3), st.integers(-2 ** 63, 2 ** 63 - 1), st.just(10 ** 400))
scalars = st.one_of(floats, ints, st.booleans(), st.sampled_from(NAMES), st.text(max_size=6))
toml_values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=7),
                            st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=4)),
                                            inner, max_size=4)),
    max_leaves=8)


def _paths(node, prefix=()):
    """Every (container, key) pair of the tree, with the container itself."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append((node, k))
            out += _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append((node, i))
            out += _paths(v, prefix + (i,))
    return out


@st.composite
def mutated_dicts(draw):
    base = draw(st.sampled_from(sorted(BASE_DICTS)))
    d = copy.deepcopy(BASE_DICTS[base])
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["leaf", "leaf", "leaf", "delete", "replace", "number", "rename",
                                   "resize", "swap", "duplicate", "add_key", "use_param"]))
        paths = _paths(d)
        if op == "leaf":  # a number of the model becomes another, often odd, number
            leaves = [(c, k) for c, k in paths
                      if isinstance(c[k], (int, float)) and not isinstance(c[k], bool)]
            if leaves:
                c, k = draw(st.sampled_from(leaves))
                c[k] = draw(st.one_of(floats, ints))
            continue
        bodies = d.get("body") if isinstance(d.get("body"), list) else None
        if op in ("swap", "duplicate") and bodies:
            i = draw(st.integers(0, len(bodies) - 1))
            j = draw(st.integers(0, len(bodies) - 1))
            if op == "swap":
                bodies[i], bodies[j] = bodies[j], bodies[i]
            else:
                bodies.insert(j, copy.deepcopy(bodies[i]))
            continue
        if op == "use_param":
            params = d.get("parameters")
            if isinstance(params, dict) and params and paths:
                name = draw(st.sampled_from(sorted(params)))
                c, k = draw(st.sampled_from(paths))
                c[k] = name
            continue
        if op == "add_key":
            dicts = [d] + [v for c, k in paths for v in [c[k]] if isinstance(v, dict)]
            target = draw(st.sampled_from(dicts))
            target[draw(st.sampled_from(KEYS))] = draw(toml_values)
            continue
        if not paths:
            continue
        c, k = draw(st.sampled_from(paths))
        if op == "delete":
            del c[k]
        elif op == "replace":
            c[k] = draw(toml_values)
        elif op == "number":  # mostly keeps the model loadable: a nearby or odd number
            c[k] = draw(floats)
        elif op == "rename" and isinstance(c, dict):
            new = draw(st.one_of(st.sampled_from(KEYS), st.text(max_size=5)))
            if new not in c:
                c[new] = c.pop(k)
        elif op == "resize" and isinstance(c[k], list):
            if c[k] and draw(st.booleans()):
                c[k].pop(draw(st.integers(0, len(c[k]) - 1)))
            else:
                c[k].append(draw(toml_values) if draw(st.booleans()) else
                            copy.deepcopy(c[k][-1]) if c[k] else 0.0)
    return d


TOML_CHARS = st.sampled_from(list('[]{}=",\'.#\n -+_0123456789eEinfatrux') + ["\\", "é", "\x00", "\x7f"])


@st.composite
def mutated_texts(draw):
    text = BASE_TEXTS[draw(st.sampled_from(sorted(BASE_TEXTS)))]
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["insert", "insert", "delete", "dup_line", "drop_line", "swap_lines",
                                   "digit", "digit", "blow_up"]))
        lines = text.split("\n")
        if op == "insert":
            at = draw(st.integers(0, len(text)))
            text = text[:at] + "".join(draw(st.lists(TOML_CHARS, min_size=1, max_size=4))) + text[at:]
        elif op == "delete":
            at = draw(st.integers(0, len(text)))
            text = text[:at] + text[at + draw(st.integers(1, 20)):]
        elif op == "blow_up":  # a very long number, or very deep nesting, at a value
            where = [m.end() for m in re.finditer(r"= ", text)]
            if where:
                at = draw(st.sampled_from(where))
                junk = draw(st.sampled_from(["9" * 5000, "1e400", "-0x7fffffffffffffffff",
                                             "[" * 1200, "[" * 300 + "]" * 300, "{a=" * 600]))
                text = text[:at] + junk + text[at:]
        elif op == "digit":  # change one digit: mostly valid TOML with another number
            where = [i for i, ch in enumerate(text) if ch.isdigit()]
            if where:
                at = draw(st.sampled_from(where))
                text = text[:at] + draw(st.sampled_from("0123456789")) + text[at + 1:]
        else:
            i = draw(st.integers(0, len(lines) - 1))
            j = draw(st.integers(0, len(lines) - 1))
            if op == "dup_line":
                lines.insert(j, lines[i])
            elif op == "drop_line":
                lines.pop(i)
            else:
                lines[i], lines[j] = lines[j], lines[i]
            text = "\n".join(lines)
    return text


def check_usable(model: Model) -> None:
    """What a loaded model must allow: the neutral-pose evaluation `spacegen check` does."""
    assert isinstance(model, Model) and model.bodies
    res = reference.evaluate(model, reference.State.neutral(model))
    for a in (res.J_star, res.system, res.rhs, res.dW01, res.com, res.Gamma, *res.M1i, *res.J1i):
        assert np.all(np.isfinite(a))
    m, c, I_G = A.inertia_from_pseudo(res.J_star)
    assert m > 0 and np.all(np.isfinite(c)) and np.all(np.isfinite(I_G))
    # and a seeded random state (pose, twist, q, qd, qdd) as the generated code sees
    moving = reference.evaluate(model, reference.random_state(model, np.random.default_rng(0)))
    assert np.all(np.isfinite(moving.dW01)) and np.all(np.isfinite(moving.h))


def outcome(fn, *args):
    """'loaded' with the model, or 'error' with the ModelError; anything else fails."""
    try:
        return "loaded", fn(*args)
    except ModelError as e:
        assert e.problems and all(isinstance(p, str) and p for p in e.problems)
        return "error", e


PROPERTY = settings(max_examples=300, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


@pytest.mark.slow
def test_random_mutations_of_model_dicts():
    seen = Counter()

    @PROPERTY
    @given(mutated_dicts())
    def run(d):
        text = dumps(d)
        kind, got = outcome(load_model_text, text, "mutated.toml")
        seen[kind] += 1
        # the dict given directly is judged the same way as its TOML text
        kind2, got2 = outcome(model_from_dict, copy.deepcopy(d), "mutated.toml")
        assert kind2 == kind, (kind, got, kind2, got2)
        if kind == "loaded":
            check_usable(got)
            assert got2.bodies == got.bodies
        elif d:
            assert got2.problems == got.problems
            assert all(p.startswith("mutated.toml: ") for p in got.problems)

    run()
    assert seen["loaded"] >= 30 and seen["error"] >= 30, seen


@pytest.mark.slow
def test_random_mutations_of_model_texts():
    seen = Counter()

    @PROPERTY
    @given(mutated_texts())
    def run(text):
        kind, got = outcome(load_model_text, text, "mutated.toml")
        seen[kind] += 1
        if kind == "loaded":
            check_usable(got)
        else:
            assert all(p.startswith("mutated.toml: ") for p in got.problems)

    run()
    assert seen["loaded"] >= 30 and seen["error"] >= 30, seen


@pytest.mark.slow
def test_random_mutations_of_model_files(tmp_path_factory):
    """The same through load_model and files, bytes included (invalid UTF-8 too)."""
    folder = tmp_path_factory.mktemp("mutated")
    seen = Counter()

    @settings(PROPERTY, max_examples=60)
    @given(mutated_texts(), st.binary(max_size=3), st.integers(0, 10 ** 6))
    def run(text, junk, at):
        raw = text.encode("utf-8")
        at %= len(raw) + 1
        path = folder / "m.toml"
        path.write_bytes(raw[:at] + junk + raw[at:])
        kind, got = outcome(load_model, path)
        seen[kind] += 1
        if kind == "loaded":
            check_usable(got)
        else:
            assert all(p.startswith(f"{path}: ") for p in got.problems)

    run()
    assert seen["error"] >= 10, seen


@pytest.mark.parametrize("name, expect", [
    ("m_", "a model name must start with a letter and have no '__' and no trailing '_'"),
    ("_m", "a model name must start with a letter"),
    ("a__b", "no '__'"),
    ("math", "would hide the standard C header <math.h>"),
    ("Stdio", "would hide the standard C header <stdio.h>"),
    ("m" * 41, "is longer than 40 characters"),
    ("sg", "'sg' and names that start 'sg_' (in any case) are reserved"),
    ("SG_arm", "are reserved: the generated C names its own helpers sg_"),
    ("sg_", "no trailing '_'"),
])
def test_model_names_that_cannot_prefix_the_generated_code(tmp_path, name, expect):
    text = (f'name = "{name}"\n[[body]]\nname = "trunk"\nmass = 1.0\ncom = [0.0, 0.0, 0.0]\n'
            'inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n')
    with pytest.raises(ModelError) as err:
        load_model_text(text, "n.toml")
    assert expect in str(err.value) and "n.toml: model, field 'name'" in str(err.value)


def test_body_name_reserved_by_the_header(tmp_path):
    text = ('name = "ok"\n[[body]]\nname = "Names"\nmass = 1.0\ncom = [0.0, 0.0, 0.0]\n'
            'inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n')
    with pytest.raises(ModelError, match="'Names' is reserved: the header defines <MODEL>_BODY_NAMES"):
        load_model_text(text, "n.toml")


def test_header_macros_lists_every_macro_an_index_macro_could_repeat():
    """Every #define of a generated header that looks like an index macro (<MODEL>_BODY_X,
    _Q_X, _P_X) but is not one is in header_macros(), which the names are checked against."""
    from generator.model.format import header_macros
    from tests.conftest import generated

    gen = generated("random:4:3:p")
    header = gen.files[f"{gen.model.name}.h"]
    prefix = gen.model.name.upper() + "_"
    index = ({f"BODY_{b.name.upper()}" for b in gen.model.bodies} | {f"Q_{c.upper()}" for c in gen.model.coordinates}
             | {f"P_{n.upper()}" for n, _ in gen.model.parameters})
    defined = {m[len(prefix):] for m in re.findall(r"^#define (\w+)", header, re.MULTILINE) if m.startswith(prefix)}
    lookalikes = {m for m in defined - index if m.startswith(("BODY_", "Q_", "P_"))}
    assert lookalikes and lookalikes <= set(header_macros())


def test_names_whose_index_macro_is_another_header_macro():
    """A body, joint or parameter whose index macro would be another of the header's
    macros is refused (bodies: the size macros of body_poses and body_kinematics)."""
    from generator.model.format import header_macros

    cases = [(kind, infix, m[len(infix):].lower()) for kind, infix in
             (("body", "BODY_"), ("joint", "Q_"), ("parameter", "P_")) for m in header_macros() if m.startswith(infix)]
    assert {"poses_m0i_size", "names"} <= {bad for kind, _, bad in cases if kind == "body"}
    for kind, infix, bad in cases:
        body = bad if kind == "body" else "arm"
        joint = bad if kind == "joint" else "j"
        params = f"[parameters]\n{bad} = 1.0\n" if kind == "parameter" else ""
        mass = f'"{bad}"' if kind == "parameter" else "1.0"
        text = (f'name = "ok"\n{params}[[body]]\nname = "trunk"\nmass = 1.0\ncom = [0.0, 0.0, 0.0]\n'
                'inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n'
                f'[[body]]\nname = "{body}"\nparent = "trunk"\n'
                f'joints = [{{ name = "{joint}", type = "revolute", axis = "y" }}]\n'
                f'mass = {mass}\ncom = [0.0, 0.0, 0.0]\ninertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n')
        with pytest.raises(ModelError, match=f"'{bad}' is reserved: the header defines <MODEL>_{infix}{bad.upper()}"):
            load_model_text(text, "n.toml")


def test_unused_parameters_are_reported(tmp_path, capsys):
    text = ('name = "ok"\n[parameters]\nk = 1.0\nm = 2.0\nax = 1.0\n[[body]]\nname = "trunk"\nmass = "m"\n'
            'com = [0.0, 0.0, 0.0]\ninertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n'
            '[[body]]\nname = "arm"\nparent = "trunk"\njoints = [{ name = "j", type = "revolute", axis = ["ax", 0.0, 1.0] }]\n'
            'mass = 1.0\ncom = [0.0, 0.0, 0.0]\ninertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n')
    assert load_model_text(text, "u.toml").unused_parameters() == ("k",)
    path = tmp_path / "u.toml"
    path.write_text(text)
    assert main(["check", str(path)]) == 0
    assert "parameter(s) k are not used by any field" in capsys.readouterr().err


# ----------------------------------------------------------------- issue 13: messages that show the problem

def test_a_triangle_violation_is_printed_with_the_digits_that_show_it(tmp_path):
    d = two_link()
    d["body"][0]["inertia"] = [0.5, 0.5, 1.00000001, 0.0, 0.0, 0.0]
    (line,) = problems(tmp_path, d)
    m = re.search(r"principal moments ([\d.e-]+) \+ ([\d.e-]+) = ([\d.e-]+) < ([\d.e-]+)$", line)
    assert m, line
    a, b, s, c = (float(x) for x in m.groups())
    assert a + b < c and s < c, line          # the printed numbers themselves break the inequality
    assert abs(c - 1.00000001) < 1e-12


def test_check_prints_a_symmetric_composite_inertia(tmp_path, capsys):
    """The yeadon person's composite inertia has zero products whose sum over the
    bodies is rounding noise of either sign (7.3e-17 against -3.8e-17)."""
    from generator.interop.yeadon_import import import_yeadon

    path = tmp_path / "person.toml"
    path.write_text(import_yeadon(DATA / "yeadon_measurements.txt").toml())
    m = load_model(path)
    _, _, I_G = A.inertia_from_pseudo(reference.evaluate(m, reference.State.neutral(m)).J_star)
    assert f"{I_G[1, 2]:.6g}" != f"{I_G[2, 1]:.6g}", "the sum must not be symmetric by itself"
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    rows = [ln.strip(" []").split(",") for ln in out.split("composite inertia")[1].splitlines()[1:4]]
    printed = np.array([[x.strip() for x in r] for r in rows])
    assert printed.shape == (3, 3) and (printed == printed.T).all(), out
    np.testing.assert_allclose(printed.astype(float), I_G, rtol=1e-5, atol=1e-12)


@pytest.mark.parametrize("name, text, kind", [
    ("robot.urdf", '<?xml version="1.0"?>\n<robot name="r"><link name="a"/></robot>\n', "URDF"),
    ("robot.xml", '<robot name="r"><link name="a"/></robot>\n', "URDF"),
    ("arm.bioMod", "version 4\nsegment a\nendsegment\n", "bioMod"),
    ("person.txt", "# measurements\nmeasurementconversionfactor: 1\nLs0p: 0.9\n", "yeadon measurement"),
])
def test_a_file_to_import_is_pointed_to_spacegen_import(tmp_path, capsys, name, text, kind):
    path = tmp_path / name
    path.write_text(text)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"spacegen: error: {path}: not a model file (TOML) but, it seems, a {kind} file: make a"
                   f" model of it with `spacegen import {path} -o model.toml`")


def test_plain_bad_toml_still_says_toml(tmp_path):
    (line,) = problems(tmp_path, 'name = "x"\n[[body]\n', "m.toml")
    assert "not valid TOML" in line and "spacegen import" not in line


def test_each_problem_is_reported_once_and_none_invented():
    """A parameter with a bad value is reported where it is defined, not again as undefined
    where it is used; a joint that repeats a parameter's name and another joint's gets both."""
    arm = ('[[body]]\nname = "trunk"\nmass = 10.0\ncom = [0.0, 0.0, 0.0]\ninertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n'
           '[[body]]\nname = "arm"\nparent = "trunk"\nxyz = ["a", 0.0, 0.0]\n'
           'joints = [{ name = "sh", type = "revolute", axis = "y" }, { name = "sh", type = "revolute", axis = "x" }]\n'
           'mass = 1.0\ncom = [0.0, 0.0, 0.0]\ninertia = [0.1, 0.1, 0.1, 0.0, 0.0, 0.0]\n')
    with pytest.raises(ModelError) as err:
        load_model_text('name = "pn"\n[parameters]\na = nan\n' + arm, "pn.toml")
    assert [p.split(": ", 1)[1] for p in err.value.problems] == [
        "parameter 'a', field 'value': must be finite, got nan",
        "body #2 'arm', joint #2 'sh', field 'name': duplicate joint name 'sh' (also body #2 'arm', joint #1 'sh')"]
    with pytest.raises(ModelError) as err:
        load_model_text('name = "pn"\n[parameters]\na = 1.0\nsh = 2.0\n' + arm, "pn.toml")
    assert [p.split(": ", 1)[1] for p in err.value.problems] == [
        "body #2 'arm', joint #1 'sh', field 'name': joint name 'sh' is also a parameter name",
        "body #2 'arm', joint #2 'sh', field 'name': duplicate joint name 'sh' (also body #2 'arm', joint #1 'sh')"]


def test_a_model_whose_trunk_system_is_numerically_singular_is_refused():
    """1e9 kg with its centre 1e9 m from the trunk frame (each number within the format's
    limits): cond(A) near 1e33, positive definite in exact arithmetic only."""
    text = ('name = "bigm"\n[[body]]\nname = "trunk"\nmass = 1e9\ncom = [1e9, 0.0, 0.0]\n'
            'inertia = [1e12, 1e12, 1e12, 0.0, 0.0, 0.0]\n')
    with pytest.raises(ModelError, match=r"bigm.toml: model: its 6x6 trunk system at the neutral pose has the"
                                         r" condition number 1.\de\+3\d \(more than 1e\+13\)"):
        load_model_text(text, "bigm.toml")
