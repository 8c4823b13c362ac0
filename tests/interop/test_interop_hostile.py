"""Hostile input for the importers: what would exhaust Python's parsers or memory, and
what a parser would otherwise drop silently, gets one clear error naming the file and item."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from generator.cli import main
from generator.errors import ModelError, SpacegenError
from generator.interop import biomod as bio
from generator.interop import urdf
from generator.interop.pin_urdf import example_robot
from generator.interop.yeadon_import import import_yeadon
from generator.model import load_model
from tests.interop.test_interop import YEADON_FILE, write


def _import_error(tmp_path, capsys, path) -> str:
    """The one error line of ``spacegen import PATH`` (exit status 2, nothing written)."""
    assert main(["import", str(path), "-o", str(tmp_path / "m.toml")]) == 2
    err = capsys.readouterr().err
    assert not (tmp_path / "m.toml").exists() and "Traceback" not in err
    return err


# ----------------------------------------------------------------------------- bioMod

TWO_LINK = bio.export_biomod(load_model("two_link"))[0]
MASS_LINE = "    mass 10.0\n"


@pytest.mark.parametrize("expr, shown", [
    ("+".join(["0.01"] * 990), "'0.01+0.01+0.01+0.01+0.01+0.01+'... (4949 characters)"),   # deep in _arith
    ("+".join(["1"] * 3000), "'1+1+1+1+1+1+1+1+1+1+1+1+1+1+1+'... (5999 characters)"),     # deep in ast.parse
    ("-" * 30000 + "1", "'------------------------------'... (30001 characters)"),         # MemoryError there
])
def test_biomod_expression_too_long_to_evaluate(tmp_path, capsys, expr, shown):
    assert TWO_LINK.count(MASS_LINE) == 2
    path = write(tmp_path, "deep.bioMod", TWO_LINK.replace(MASS_LINE, f"    mass {expr}\n", 1))
    line = TWO_LINK.splitlines().index(MASS_LINE.rstrip("\n")) + 1
    assert _import_error(tmp_path, capsys, path) == (
        f"spacegen: error: {path}: line {line}: segment 'link1': mass: {shown}: the expression is too long"
        f" (spacegen reads at most {bio.MAX_OPERATORS} operators and parentheses in one number)\n")


def test_biomod_expression_within_the_limit_is_read():
    n = bio.MAX_OPERATORS // 2
    text = TWO_LINK.replace(MASS_LINE, f"    mass {'+'.join(['0.5'] * (n + 1))}\n", 1)
    assert bio.parse_biomod(text, "ok.bioMod").segments[0].mass == pytest.approx(0.5 * (n + 1))
    deep = TWO_LINK.replace(MASS_LINE, f"    mass {'(' * n}4{')' * n}\n", 1)
    assert bio.parse_biomod(deep, "ok.bioMod").segments[0].mass == 4.0


@pytest.mark.parametrize("exc", [RecursionError, MemoryError])
def test_biomod_parser_out_of_stack_or_memory_is_a_clear_error(monkeypatch, exc):
    """The fallback behind the length check."""
    def fail(*args, **kwargs):
        raise exc()

    monkeypatch.setattr(bio.ast, "parse", fail)
    with pytest.raises(ModelError) as err:
        bio.parse_biomod("version 4\n", "r.bioMod")
    assert str(err.value) == (f"r.bioMod: line 1: the version: '4': the expression is too long (spacegen reads at"
                              f" most {bio.MAX_OPERATORS} operators and parentheses in one number)")


JOINTS_LINE = "    // spacegen: joints q1\n"


@pytest.mark.parametrize("change, expected", [
    (("    rotations z\n", "    rotations z\n    ranges -1\n"),
     "line 27: segment 'link2': ranges (two numbers per degree of freedom): expected 2 numbers, got 1 and then"
     " the '// spacegen: joints q1' line (line 28)"),
    (("    rotations z\n", "    rotations\n"),
     "line 26: segment 'link2': rotations must be letters among x, y, z (like xyz), got the"
     " '// spacegen: joints q1' line (line 27)"),
    (("    rotations z\n" + JOINTS_LINE, "    rotations\n"),
     "line 26: segment 'link2': rotations must be letters among x, y, z (like xyz), got 'mass' (line 27)"),
    (("    rotations z\n" + JOINTS_LINE, "    rotations z\n    mass\n" + JOINTS_LINE),
     "line 28: the '// spacegen: joints q1' line comes where segment 'link2': mass was expected"),
    (("    parent link1\n", "    parent\n" + JOINTS_LINE),
     "line 24: the '// spacegen: joints q1' line comes where the parent of segment 'link2' was expected"),
    (("gravity 0.0 0.0 -9.81\n", "variables\n    $a 1\n"),
     "line 12: variables: expected a $name or 'endvariables', got 'segment'"),
    (("version 4\n", "version 4\nvariables\n    $a 1\n"),
     "line 5: variables: expected a $name or 'endvariables', got the '// spacegen: model two_link' line"),
])
def test_biomod_errors_name_the_next_real_token(change, expected):
    assert TWO_LINK.count(change[0]) == 1
    with pytest.raises(ModelError) as err:
        bio.parse_biomod(TWO_LINK.replace(*change), "bad.bioMod")
    assert str(err.value) == f"bad.bioMod: {expected}"


def test_biomod_numbers_cut_by_the_end_of_the_file():
    with pytest.raises(ModelError) as err:
        bio.parse_biomod(TWO_LINK.rsplit("    com", 1)[0] + "    com 1.0\n", "cut.bioMod")
    assert str(err.value) == ("cut.bioMod: line 29: segment 'link2': com: expected 3 numbers, got 1 and then the end"
                              " of the file")


# ----------------------------------------------------------------------------- yeadon

def _alias_bomb(levels: int) -> str:
    lines = ["a: &a [1,1,1,1,1,1,1,1,1]"]
    for prev, key in zip("abcdefghi", "bcdefghij"[:levels - 1]):
        lines.append(f"{key}: &{key} [" + ",".join([f"*{prev}"] * 9) + "]")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("text, expected", [
    (_alias_bomb(5), "line 1, column 4: not a yeadon measurement file (YAML `key: value` lines): the anchor &a"
                     " is not allowed (a measurement is a plain number)"),
    ("Ls0p: 0.9\nLs1p: *a\n", "line 2, column 7: not a yeadon measurement file (YAML `key: value` lines): the"
                              " alias *a is not allowed (a measurement is a plain number)"),
    ("a: " + "[" * 5000 + "]" * 5000 + "\n",
     "line 1, column 13: not a yeadon measurement file (YAML `key: value` lines): nested more than 10 levels"
     " deep (a measurement is a plain number)"),
])
def test_yeadon_anchors_aliases_and_deep_nesting_are_refused(tmp_path, capsys, text, expected):
    path = write(tmp_path, "hostile.txt", text)
    assert _import_error(tmp_path, capsys, path) == f"spacegen: error: {path}: {expected}\n"


@pytest.mark.parametrize("exc", [RecursionError, MemoryError])
def test_yeadon_yaml_out_of_stack_or_memory_is_a_clear_error(tmp_path, monkeypatch, exc):
    import yaml

    def fail(*args, **kwargs):
        raise exc()

    monkeypatch.setattr(yaml, "load", fail)
    path = write(tmp_path, "deep.txt", "a: 1\n")
    with pytest.raises(ModelError, match="deep.txt: not a yeadon measurement file .*: nested too deeply or too large"):
        import_yeadon(path)


def test_yeadon_integer_beyond_float_is_not_finite(tmp_path):
    text = YEADON_FILE.read_text()
    assert text.count("Ls1L: 0.055\n") == 1
    path = write(tmp_path, "huge.txt", text.replace("Ls1L: 0.055\n", "Ls1L: 1" + "0" * 400 + "\n"))
    line = text.splitlines().index("Ls1L: 0.055") + 1
    with pytest.raises(ModelError) as err:
        import_yeadon(path)
    assert str(err.value) == f"{path}: line {line}: Ls1L: {'1' + '0' * 29}... (401 characters) is not finite"


# ----------------------------------------------------------------------------- URDF

INERTIAL = '<inertial><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>'


def _robot(l1=INERTIAL, joint='<origin xyz="0 0 1"/><axis xyz="0 1 0"/>', child='<child link="l1"/>') -> str:
    return (f'<robot name="r"><link name="base">{INERTIAL}</link><link name="l1">{l1}</link>'
            f'<link name="c">{INERTIAL}</link>'
            f'<joint name="j1" type="continuous"><parent link="base"/>{child}{joint}</joint>'
            '<joint name="j2" type="continuous"><parent link="l1"/><child link="c"/></joint></robot>')


@pytest.mark.parametrize("urdf_text, expected", [
    (_robot(l1=INERTIAL + INERTIAL.replace('"1"', '"2"')), "<link> 'l1' has 2 <inertial> elements: URDF allows one"),
    (_robot(l1=INERTIAL.replace('<mass value="1"/>', '<mass value="1"/><mass value="2"/>')),
     "<link> 'l1': its <inertial> has 2 <mass> elements: URDF allows one"),
    (_robot(l1=INERTIAL.replace("<mass", '<origin xyz="0 0 1"/><origin xyz="0 0 2"/><mass')),
     "<link> 'l1': its <inertial> has 2 <origin> elements: URDF allows one"),
    (_robot(joint='<origin xyz="0 0 1"/><origin xyz="0 0 2"/><axis xyz="0 1 0"/>'),
     "<joint> 'j1' has 2 <origin> elements: URDF allows one"),
    (_robot(joint='<axis xyz="0 1 0"/><axis xyz="1 0 0"/>'), "<joint> 'j1' has 2 <axis> elements: URDF allows one"),
    (_robot(child='<child link="l1"/><child link="c"/>'),
     "<joint> 'j1' has 2 <child> elements (links 'l1', 'c'): a joint has one child link"),
    (_robot(child='<child link="l1"/><parent link="c"/>'),
     "<joint> 'j1' has 2 <parent> elements (links 'base', 'c'): a joint has one parent link"),
])
def test_urdf_repeated_elements_are_refused(tmp_path, capsys, urdf_text, expected):
    assert urdf.import_urdf(write(tmp_path, "ok.urdf", _robot())).model.nq == 2
    path = write(tmp_path, "r.urdf", urdf_text)
    assert _import_error(tmp_path, capsys, path) == f"spacegen: error: {path}: {expected}\n"


def test_urdf_files_of_example_robot_data_repeat_no_element():
    try:
        robots = example_robot("solo12").parents[2]
    except SpacegenError as e:
        pytest.skip(str(e))
    files = sorted(robots.rglob("*.urdf"))
    assert len(files) > 50
    for path in files:
        try:
            urdf._check_structure(str(path), ET.parse(path).getroot())
        except ModelError as e:
            assert not [p for p in e.problems if "elements" in p], path
