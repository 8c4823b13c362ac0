"""`spacegen generate`: output folder, summary, and no half-written output on failure."""


from pathlib import Path

import pytest

from generator import cli
from generator.errors import SpacegenError
from tests.conftest import ROOT


def test_generate_writes_and_summarises(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["generate", "two_link", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "two_link_trunk_acc" in text and "flops" in text and "generated two_link in" in text
    names = {p.name for p in out.iterdir()}
    assert {"two_link.h", "two_link.c", "two_link_casadi.py", "two_link_trunk_acc.casadi"} <= names
    assert not [n for n in names if n.startswith(".")], "temporary files left behind"


def test_failure_leaves_earlier_files_untouched(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "two_link.c").write_text("old\n")
    (out / "two_link.h").write_text("old header\n")
    from generator import pipeline

    def broken(*a, **k):
        raise SpacegenError("emission failed on purpose")

    monkeypatch.setattr(pipeline.emit_casadi, "render", broken)
    assert cli.main(["generate", "two_link", "-o", str(out)]) == 2
    assert "emission failed on purpose" in capsys.readouterr().err
    assert (out / "two_link.c").read_text() == "old\n"
    assert (out / "two_link.h").read_text() == "old header\n"
    assert sorted(p.name for p in out.iterdir()) == ["two_link.c", "two_link.h"]


def test_bad_model_for_generate(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[[body]]\nname = "t"\nmass = 0\ncom = [0, 0, 0]\ninertia = [1, 1, 1, 0, 0, 0]\n')
    assert cli.main(["generate", str(bad), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: body #1 't', field 'mass'" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_unwritable_outputs_are_errors_not_tracebacks(tmp_path, capsys):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    for argv in (["generate", "two_link", "-o", str(blocker)],
                 ["generate", "two_link", "-o", str(blocker / "sub")],
                 ["lock", "two_link", "--lock", "q1", "-o", str(blocker / "m.toml")],
                 ["export", "two_link", "-o", str(tmp_path)]):
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert "spacegen: error:" in err and "Traceback" not in err, argv
    assert blocker.read_text() == "x"


def test_a_folder_in_the_way_leaves_every_file_untouched(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "two_link.c").write_text("old\n")
    (out / "two_link_integrators.c").mkdir()
    assert cli.main(["generate", "two_link", "-o", str(out)]) == 2
    assert "two_link_integrators.c: is a folder; nothing was written" in capsys.readouterr().err
    assert (out / "two_link.c").read_text() == "old\n"
    assert sorted(p.name for p in out.iterdir()) == ["two_link.c", "two_link_integrators.c"]


@pytest.mark.parametrize("args, expected", [
    (["frob"], "spacegen: error: argument command: invalid choice: 'frob'"),
    ([], "spacegen: error: the following arguments are required: command (see spacegen -h)"),
    (["check", "two_link", "--frob", "x"],
     "spacegen: error: check: unrecognized arguments: --frob x (see spacegen check -h)"),
    (["simulate", "two_link", "--motion", "m.csv", "--out", "o.csv", "--dt", "nan"],
     "spacegen: error: simulate: argument --dt: 'nan' is not finite (see spacegen simulate -h)"),
    (["simulate", "two_link", "--motion", "m.csv", "--out", "o.csv", "--method", "euler"],
     "spacegen: error: simulate: argument --method: invalid choice: 'euler'"),
    (["export", "two_link"], "spacegen: error: export: the following arguments are required: -o/--output"),
])
def test_argument_errors_are_one_line(capsys, args, expected):
    with pytest.raises(SystemExit) as ex:
        cli.main(args)
    err = capsys.readouterr().err
    assert ex.value.code == 2 and err.startswith(expected) and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("args, dest, expected", [
    (["simulate", "two_link", "--motion", "m.csv", "--out", "o.csv", "--twist", "-1,0,0,0,0,0.5"],
     "twist", "-1,0,0,0,0,0.5"),
    (["simulate", "two_link", "--motion", "m.csv", "--out", "o.csv", "--twist", "-.5e-3,0,0,0,0,0"],
     "twist", "-.5e-3,0,0,0,0,0"),
    (["simulate", "two_link", "--motion", "m.csv", "--out", "o.csv", "--pose",
      "-1,0,0,0,0,-1,0,0,0,0,1,0,0,0,0,1"], "pose", "-1,0,0,0,0,-1,0,0,0,0,1,0,0,0,0,1"),
    (["sweep", "two_link", "--motion", "m.csv", "--out", "o.csv", "--vary", "wx=0:1:2", "--twist",
      "-2E+1,0,0,0,0,0"], "twist", "-2E+1,0,0,0,0,0"),
])
def test_a_value_that_starts_with_a_minus_sign_is_a_value(args, dest, expected):
    """argparse alone reads ``-1,0,...`` and ``-.5e-3`` as unknown options ("expected one
    argument"): such words are the option's value."""
    assert getattr(cli.build_parser().parse_args(args), dest) == expected


def test_a_negative_number_gets_the_option_s_own_message(tmp_path, capsys):
    (tmp_path / "m.csv").write_text("t,q1\n" + "".join(f"{k / 10},{k / 100}\n" for k in range(11)))
    code = cli.main(["simulate", "two_link", "--motion", str(tmp_path / "m.csv"), "--out", str(tmp_path / "o.csv"),
                     "--dt", "-1e-3"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("spacegen: error:") and "--dt" in err and "positive" in err, err
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.slow
def test_piped_output_is_not_wrapped_and_a_closed_pipe_is_quiet(tmp_path):
    import subprocess
    import sys

    long_name = tmp_path / ("x" * 90)
    long_name.mkdir()
    run = subprocess.run([sys.executable, "-m", "generator.cli", "generate", "two_link", "-o", str(long_name)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert any(line.startswith("generated two_link in") and str(long_name) in line
               for line in run.stdout.splitlines())
    p = subprocess.Popen([sys.executable, "-m", "generator.cli", "check", "gymnast"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=300) == 1 and "Traceback" not in err and err == ""


def test_generate_never_overwrites_its_model_file(tmp_path, capsys):
    text = (ROOT / "generator" / "models" / "two_link.toml").read_text()
    model = tmp_path / "two_link.h"        # a model file named like the header it would generate
    model.write_text(text)
    assert cli.main(["generate", str(model), "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "is the input" in err and model.read_text() == text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two_link.h"]


def _generated_twice(tmp_path):
    """An output folder generated from two_link, and a changed two_link to generate again."""
    out = tmp_path / "out"
    assert cli.main(["generate", "two_link", "-o", str(out)]) == 0
    text = (ROOT / "generator" / "models" / "two_link.toml").read_text()
    changed = tmp_path / "two_link.toml"
    changed.write_text(text.replace("\nmass = 10.0\n", "\nmass = 12.5\n", 1))
    assert changed.read_text() != text
    return out, changed, {p.name: p.read_bytes() for p in out.iterdir()}


def _unchanged(out, before):
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before, "old files changed or temporaries left"


@pytest.mark.parametrize("how", ["rename", "write", "write-protected", "folder", "unwritable-folder"])
def test_generate_replaces_all_files_or_none(tmp_path, capsys, monkeypatch, how):
    """Issue 13: one old file that cannot be replaced (a failing rename, a full disk, a
    write-protected file, a folder in its place, a folder that takes no new file) leaves
    every old file as it was, and the error names that file, not a temporary one."""
    import os

    out, changed, before = _generated_twice(tmp_path)
    capsys.readouterr()
    victim = out / "two_link.h"
    if how == "rename":
        real = os.replace
        monkeypatch.setattr(os, "replace", lambda s, d: (_ for _ in ()).throw(OSError(5, "Input/output error"))
                            if Path(d).name == victim.name else real(s, d))
    elif how == "write":
        real_write = os.write
        calls = []

        def write(fd, data):
            calls.append(1)
            if len(calls) == 3:
                raise OSError(28, "No space left on device")
            return real_write(fd, data)
        monkeypatch.setattr(os, "write", write)
    elif how == "write-protected":
        victim.chmod(0o444)
        before = {p.name: p.read_bytes() for p in out.iterdir()}
    elif how == "folder":
        victim.unlink()
        victim.mkdir()
        before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    elif how == "unwritable-folder":
        real_open = os.open
        def refusing(p, flags, *a):
            if flags & os.O_CREAT and Path(p).parent == out:
                raise PermissionError(13, "Permission denied")
            return real_open(p, flags, *a)
        monkeypatch.setattr(os, "open", refusing)
    assert cli.main(["generate", str(changed), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"spacegen: error: {out}/"), err
    assert ".partial" not in err and ".old" not in err and "nothing was written" in err, err
    if how in ("rename", "write-protected", "folder"):
        assert f"{victim}:" in err, err
    if how == "folder":
        assert victim.is_dir() and not list(victim.iterdir())
        out_files = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
        assert out_files == before and sorted(p.name for p in out.iterdir()) == sorted([*before, victim.name])
    else:
        _unchanged(out, before)


def test_generate_interrupted_while_renaming_keeps_the_old_set(tmp_path, capsys, monkeypatch):
    import os

    out, changed, before = _generated_twice(tmp_path)
    real = os.replace
    calls = []

    def replace(s, d):
        calls.append(d)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(s, d)

    monkeypatch.setattr(os, "replace", replace)
    assert cli.main(["generate", str(changed), "-o", str(out)]) == 130
    assert len(calls) == 3
    _unchanged(out, before)


def test_generate_into_new_folders_leaves_none_behind_on_failure(tmp_path, capsys, monkeypatch):
    import os

    real = os.replace
    monkeypatch.setattr(os, "replace", lambda s, d: (_ for _ in ()).throw(OSError(28, "No space left on device"))
                        if Path(d).suffix == ".casadi" else real(s, d))
    assert cli.main(["generate", "two_link", "-o", str(tmp_path / "a" / "b")]) == 2
    assert list(tmp_path.iterdir()) == []


def test_interrupted_while_the_command_is_imported(capsys, monkeypatch):
    """Ctrl-C in the first second (the command's modules, symengine, still loading)."""
    def interrupted(name):
        raise KeyboardInterrupt
    monkeypatch.setattr(cli, "_module", interrupted)
    assert cli.main(["generate", "two_link"]) == 130
    assert capsys.readouterr().err == "spacegen: interrupted\n"


@pytest.mark.parametrize("argv, what", [
    (["generate", "two_link", "-o", ""], "-o/--output"), (["check", ""], "model"),
    (["lock", "two_link", "--keep", "q1", "-o", ""], "-o/--output"),
    (["export", "two_link", "--format", "urdf", "-o", ""], "-o/--output"),
    (["import", "", "-o", "m.toml"], "file"),
    (["simulate", "two_link", "--motion", "m.csv", "--out", " "], "--out"),
    (["analyze", "", "--pair", "a", "b"], "POSES"),
    (["sweep", "two_link", "--motion", "m.csv", "--vary", "wx=0:1:2", "--out", ""], "--out"),
    (["animate", "t.csv", "--model", "two_link", "-o", ""], "-o/--output"),
    (["verify", "two_link", "--generated", ""], "--generated"),
])
def test_an_empty_path_is_refused(argv, what, tmp_path, capsys, monkeypatch):
    """'' would mean the current folder (generate wrote into its default folder instead)."""
    monkeypatch.chdir(tmp_path)
    try:
        code = cli.main(argv)
    except SystemExit as exit_:
        code = exit_.code
    assert code == 2
    assert f"argument {what}: an empty path" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_check_and_import_print_the_mass_of_one_summary(tmp_path, capsys):
    """check's mass, centre of mass and inertia and import's total mass come from
    generator.model.mass_summary (the neutral pose, the default parameters)."""
    from generator.model import load_model, mass_summary

    model = load_model(str(ROOT / "tests" / "data" / "param_axes.toml"))
    mass = mass_summary(model)
    assert mass.mass == sum(float(model.resolver()(b.mass)) for b in model.bodies)
    assert (mass.inertia == mass.inertia.T).all() and mass.com.shape == (3,)
    assert cli.main(["check", str(ROOT / "tests" / "data" / "param_axes.toml")]) == 0
    out = capsys.readouterr().out
    assert f"total mass: {mass.mass:.6g} kg" in out
    assert f"centre of mass: [{', '.join(f'{x:.6g}' for x in mass.com)}] m" in out
    urdf = tmp_path / "m.urdf"
    assert cli.main(["export", "gymnast", "-o", str(urdf)]) == 0
    assert cli.main(["import", str(urdf), "-o", str(tmp_path / "m.toml")]) == 0
    assert f", {mass_summary(load_model('gymnast')).mass:.6g} kg -> " in capsys.readouterr().out
