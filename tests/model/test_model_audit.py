"""Audit of the model format's documented rules on unusual models (docs/model-format.md).

Each expected outcome comes from the documented rules, not from the code's own output.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from generator.cli import main
from generator.errors import ModelError
from generator.model import MAX_NAME, load_model_text
from generator.model.format import MAX_MODEL_NAME, header_macros

TRUNK = ('[[body]]\nname = "{trunk}"\nmass = 1.0\ncom = [0.0, 0.0, 0.0]\n'
         'inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n')
LINE = re.compile(r"^spacegen: error: (\S+): (model|body #\d+ '\w+'|parameter '\w+'|body #\d+ '\w+', joint #\d+ '\w+')"
                  r"(, field '[\w\[\]]+')?: .+$")


def _model(name: str, body: str = "b", joint: str = "j", param: str = "k") -> str:
    return (f'name = "{name}"\n[parameters]\n{param} = 1.0\n' + TRUNK.format(trunk="trunk")
            + f'[[body]]\nname = "{body}"\nparent = "trunk"\n'
            f'joints = [{{ name = "{joint}", type = "revolute", axis = "y" }}]\n'
            f'mass = "{param}"\ncom = [0.0, 0.0, 0.0]\ninertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n')


# --------------------------------------------- macros distinct in their first 63 characters

def _first63_twins():
    """(kind, model name, item name, the other macro): an index macro <MODEL>_<INFIX>_<NAME> of
    exactly 63 characters that is the first 63 characters of one of the header's longer macros."""
    cases = []
    for infix, kind in (("BODY_", "body"), ("Q_", "joint"), ("P_", "parameter")):
        for own in header_macros():
            if not own.startswith(infix):
                continue
            for n in range(1, MAX_MODEL_NAME + 1):
                model = ("m" * n)
                full = f"{model.upper()}_{own}"
                if len(full) > MAX_NAME:
                    item = full[:MAX_NAME][len(model) + 1 + len(infix):].lower()
                    if item and not item.endswith("_") and not item.startswith("_"):
                        cases.append((kind, model, item, full))
    return cases


def test_there_are_macros_that_long():
    """The rule matters: with a 40-character model name, body_kinematics' size macros are
    longer than 63 characters."""
    kinds = {k for k, *_ in _first63_twins()}
    assert "body" in kinds


@pytest.mark.parametrize("kind, model, item, full", _first63_twins())
def test_index_macro_must_differ_from_header_macros_within_63(kind, model, item, full):
    """docs/model-format.md: the model name is at most 40 characters "so that ... the header's
    macros differ within their first 63".  A body whose <MODEL>_BODY_<NAME> is the first 63
    characters of <MODEL>_BODY_KINEMATICS_H1I_SIZE would be the same macro to a C99 compiler
    that keeps only the guaranteed 63, so it is refused, naming the body and field."""
    args = {"body": item} if kind == "body" else {"joint": item} if kind == "joint" else {"param": item}
    text = _model(model, **args)
    with pytest.raises(ModelError) as e:
        load_model_text(text, "t.toml")
    lines = e.value.problems
    assert len(lines) == 1, lines
    assert "field 'name'" in lines[0] and full in lines[0] and item in lines[0]


def test_index_macro_one_shorter_is_fine():
    """The same names one character shorter give a 62-character macro: distinct, accepted."""
    for kind, model, item, _ in _first63_twins():
        short = item[:-1].rstrip("_")
        if not short:
            continue
        args = {"body": short} if kind == "body" else {"joint": short} if kind == "joint" else {"param": short}
        load_model_text(_model(model, **args), "t.toml")


def test_cli_reports_the_63_character_twin(tmp_path, capsys):
    model = "a" * 40
    path = tmp_path / "twin.toml"
    path.write_text(_model(model, body="kinematics_h1i_si"))
    out = tmp_path / "out"
    assert main(["generate", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and LINE.match(err[0]), err
    assert "body #2 'kinematics_h1i_si', field 'name'" in err[0]
    assert not out.exists()


# --------------------------------------------- verify --generated with a damaged CasADi module

@pytest.fixture(scope="module")
def two_link_files():
    from tests.conftest import generated
    return generated("two_link").files


@pytest.mark.parametrize("damage", ["def (:\n", "raise RuntimeError('edited')\n", "def functions():\n    return 1/0\n"])
def test_verify_damaged_casadi_module_is_bad_input(tmp_path, capsys, two_link_files, damage):
    """A hand-edited or truncated <name>_casadi.py in the --generated folder (its recorded model
    hash still right) is bad input: one `spacegen: error: FILE: ...` line, exit status 2, no
    traceback (README: bad input gets one error line and status 2)."""
    folder = tmp_path / "gen"
    folder.mkdir()
    for fname, text in two_link_files.items():
        if isinstance(text, str):
            (folder / fname).write_text(text)
    casadi = folder / "two_link_casadi.py"
    casadi.write_text(casadi.read_text() + damage)
    assert main(["verify", "two_link", "--generated", str(folder), "--states", "1"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("spacegen: error:")]
    assert len(err) == 1 and str(casadi) in err[0], err


# --------------------------------------------- generate --real float of a model beyond float's range

def test_float_refusal_names_the_model_file(tmp_path, capsys):
    """docs/verification.md: a constant above FLT_MAX cannot be written, so `generate --real
    float` refuses the model, naming the constant.  A valid model (masses may be as small as
    they like) whose folded constants leave float's range is bad input like any other: one
    `spacegen: error: FILE: ...` line naming the model file, status 2, nothing written."""
    path = tmp_path / "light.toml"
    path.write_text('name = "light"\n' + TRUNK.format(trunk="trunk").replace("mass = 1.0", "mass = 1e-300")
                    .replace("[1.0, 1.0, 1.0,", "[1e-300, 1e-300, 1e-300,"))
    load_model_text(path.read_text(), str(path))   # valid by the model rules
    out = tmp_path / "out"
    assert main(["generate", str(path), "-o", str(out), "--real", "float"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"spacegen: error: {path}: ") and "beyond the range of float" in err[0], err
    assert not out.exists()


# --------------------------------------------- one line per problem, whatever the names hold

BREAKS = ["\n", "\r", "\x0b", "\x0c", "\x1c", "\x1e", "\x85", "\u2028", "\u2029", "\x00", "\x1b[31m"]


def _q(s: str) -> str:
    """``s`` as a TOML basic string."""
    return '"' + "".join(c if c.isprintable() and c not in '"\\' else f"\\u{ord(c):04x}" for c in s) + '"'


def _hostile_texts(s: str) -> dict[str, str]:
    """Model texts with ``s`` in a body name, a joint name, a parameter name, an unknown key,
    a parent and the line of a TOML syntax error."""
    child = ('[[body]]\nname = {body}\nparent = {parent}\n'
             'joints = [{{ name = {joint}, type = "revolute", axis = "y" }}]\n'
             'mass = 1.0\ncom = [0.0, 0.0, 0.0]\ninertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]\n')
    top = 'name = "m"\n'
    ok = {"body": '"arm"', "parent": '"trunk"', "joint": '"j"'}
    trunk = TRUNK.format(trunk="trunk")
    return {
        "body": top + trunk + child.format(**{**ok, "body": _q(f"a{s}b")}),
        "joint": top + trunk + child.format(**{**ok, "joint": _q(f"j{s}k")}),
        "parent": top + trunk + child.format(**{**ok, "parent": _q(f"tr{s}unk")}),
        "parameter": top + f"[parameters]\n{_q(f'p{s}q')} = 1.0\n" + trunk,
        "key": top + f"{_q(f'x{s}y')} = 1\n" + trunk,
        "cycle": top + trunk + child.format(**{**ok, "body": _q(f"a{s}"), "parent": _q(f"b{s}")})
        + child.format(body=_q(f"b{s}"), parent=_q(f"a{s}"), joint='"j2"'),
        "syntax": top + trunk + f"junk = 1.0 {s} oops\n",
    }


@pytest.mark.parametrize("s", BREAKS, ids=[f"U+{ord(s[0]):04X}" for s in BREAKS])
@pytest.mark.parametrize("where", list(_hostile_texts("x")))
def test_each_problem_is_one_line(where, s):
    """README: bad input gets one `spacegen: error: FILE: ITEM, field 'F': problem` line per
    problem.  A name holding a line break (or another control character, which would also
    reach the terminal raw) must not split the line: it is shown escaped."""
    text = _hostile_texts(s)[where]
    with pytest.raises(ModelError) as e:
        load_model_text(text, "h.toml")
    for line in e.value.problems:
        assert len(line.splitlines()) == 1, line
        assert not any(ord(c) < 0x20 and c != "\t" or c == "\x7f" for c in line), repr(line)
        assert line.startswith("h.toml: "), line


@pytest.mark.parametrize("where", ["body", "joint", "parent", "parameter", "key", "cycle"])
def test_a_huge_name_is_shortened_in_the_problem(where):
    """A 100000-character name is shown shortened, not repeated in full in each line."""
    text = _hostile_texts("x" * 100000)[where]
    with pytest.raises(ModelError) as e:
        load_model_text(text, "h.toml")
    for line in e.value.problems:
        assert len(line) < 1000, (len(line), line[:200])


def test_a_folder_named_like_a_bundled_model_does_not_hide_it(tmp_path, monkeypatch):
    """`spacegen generate two_link -o two_link` makes a folder two_link/ here; the name still
    means the bundled model (it was "two_link: is a folder, not a model file")."""
    from generator.model import load_model, model_file
    from generator.model.load import bundled_model_path
    monkeypatch.chdir(tmp_path)
    (tmp_path / "two_link").mkdir()
    assert load_model("two_link").name == "two_link"
    assert model_file("two_link") == Path(str(bundled_model_path("two_link")))
    (tmp_path / "gymnast").write_text("not a model")      # a file of that name is the file
    with pytest.raises(ModelError, match="gymnast"):
        load_model("gymnast")
