"""`spacegen generate`: output folder, summary, and no half-written output on failure."""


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
    (["frob"], "spacegen: error: spacegen: argument command: invalid choice: 'frob'"),
    ([], "spacegen: error: spacegen: the following arguments are required: command"),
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
