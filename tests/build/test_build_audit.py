"""The library cache and the compiler handling of generator/build/compile.py under damage,
odd environments and concurrent use: a damaged cached library is never loaded, a cache
that cannot be written or a compiler that does not compile is a SpacegenError naming it,
and the cache key tells apart everything that changes the library."""

import ctypes
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from generator import build, reference
from generator.errors import SpacegenError
from tests.conftest import ROOT, generated


def c_files(files):
    """The sources that ``build.load`` compiles (the self-test aside)."""
    return {k: v for k, v in files.items() if k.endswith((".c", ".h")) and not k.endswith("_selftest.c")}


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv("SPACEGEN_CACHE", str(folder))
    monkeypatch.delenv("CC", raising=False)
    return folder


@pytest.fixture(scope="module")
def two_link():
    return generated("two_link")


def neutral_acc(cm, model):
    st = reference.State.neutral(model)
    return cm.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd)


def script(folder: Path, name: str, body: str) -> str:
    path = folder / name
    path.write_text("#!/bin/sh\n" + body)
    path.chmod(0o755)
    return str(path)


# -- damaged cache entries -------------------------------------------------------------------

@pytest.mark.parametrize("damage", ["half", "last-bytes", "flipped", "empty", "random"])
def test_a_damaged_cached_library_is_rebuilt_before_anything_loads_it(cache, two_link, damage):
    """A library cut short (dlopen of one maps pages past its end: SIGBUS), one with a byte
    changed, empty or random bytes: compile_shared rebuilds it instead of handing it out."""
    files = c_files(two_link.files)
    lib = build.compile_shared(files, fast=False).path
    good = lib.read_bytes()
    rng = np.random.default_rng(7)
    bad = {"half": good[:len(good) // 2], "last-bytes": good[:-48], "empty": b"",
           "flipped": good[:len(good) // 2] + bytes([good[len(good) // 2] ^ 0x40]) + good[len(good) // 2 + 1:],
           "random": rng.integers(0, 256, len(good), dtype=np.uint8).tobytes()}[damage]
    lib.write_bytes(bad)
    again = build.compile_shared(files, fast=False).path
    assert again == lib
    got = lib.read_bytes()
    assert got != bad and got[:4] == b"\x7fELF" and len(got) == len(good)
    cm = build.load(two_link.model, two_link.files, fast=False)
    assert np.allclose(neutral_acc(cm, two_link.model), [0, 0, 0, 0, 0, -9.81], atol=1e-12)
    assert not [p.name for p in cache.iterdir() if p.name.startswith(".")]


LOADER = """
import json, sys
import numpy as np
from generator import build, reference
from generator.model import load_model
files = json.loads(open(sys.argv[1]).read())
model = load_model("two_link")
cm, ci = build.compiled(model, files)
st = reference.State.neutral(model)
assert np.allclose(cm.trunk_acc(st.M01, st.W01, st.q, st.qd, st.qdd), [0, 0, 0, 0, 0, -9.81])
print(cm.path)
"""


def loaders(tmp_path, gen, k: int) -> list[subprocess.Popen]:
    """``k`` processes started at once, each loading the two_link library through the cache
    and checking one call: they print its path."""
    (tmp_path / "files.json").write_text(json.dumps(gen.files))
    (tmp_path / "loader.py").write_text(LOADER)
    return [subprocess.Popen([sys.executable, str(tmp_path / "loader.py"), str(tmp_path / "files.json")], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(k)]


def finished(procs) -> str:
    """The one library path that the processes ``procs`` printed; every one must succeed
    (a process killed by SIGBUS, -7, loaded a truncated library)."""
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0] * len(procs), [o[1][-2000:] for o in outs]
    (path,) = {o[0].strip() for o in outs}
    return path


def test_a_truncated_library_does_not_crash_a_fresh_process(cache, two_link, tmp_path):
    """The same in a process of its own (where the old code died of SIGBUS)."""
    lib = build.compile_shared(c_files(two_link.files)).path
    lib.write_bytes(lib.read_bytes()[:4096])
    assert finished(loaders(tmp_path, two_link, 1)) == str(lib)


def test_an_entry_being_rebuilt_never_lacks_its_library(cache, two_link, monkeypatch):
    """Rebuilding an entry (a concurrent process may be loading it) replaces its files by
    renames over them: at no rename is the library missing from the entry."""
    files = c_files(two_link.files)
    lib = build.compile_shared(files, fast=False).path
    seen = []
    real_rename, real_replace = Path.rename, os.replace

    def rename(self, target):
        seen.append(lib.is_file())
        return real_rename(self, target)

    def replace(src, dst, **kw):
        seen.append(lib.is_file())
        return real_replace(src, dst, **kw)

    monkeypatch.setattr(Path, "rename", rename)
    monkeypatch.setattr(os, "replace", replace)
    assert build.compile_shared(files, fast=False, rebuild=True).path == lib
    monkeypatch.undo()
    assert seen and all(seen), seen
    assert lib.read_bytes()[:4] == b"\x7fELF"


def test_two_processes_building_the_same_model_at_once_both_succeed(cache, two_link, tmp_path):
    """Both with an empty cache, then both with a truncated library: both get a library
    that loads and computes right."""
    for round_ in range(2):
        path = Path(finished(loaders(tmp_path, two_link, 2)))
        path.write_bytes(path.read_bytes()[:5000])
    assert not [p.name for p in cache.iterdir() if p.name.startswith(".")]


# -- the cache folder ------------------------------------------------------------------------

def test_a_cache_that_is_a_file_is_a_clear_error(tmp_path, monkeypatch, two_link):
    where = tmp_path / "not-a-folder"
    where.write_text("")
    monkeypatch.setenv("SPACEGEN_CACHE", str(where))
    with pytest.raises(SpacegenError, match=f"{where}.*SPACEGEN_CACHE"):
        build.compile_shared(c_files(two_link.files))
    with pytest.raises(SpacegenError, match=f"{where}.*SPACEGEN_CACHE"):
        build.compile_shared(c_files(two_link.files), fast=False)
    with pytest.raises(SpacegenError, match=f"{where}.*SPACEGEN_CACHE"):
        build.c_sources(two_link.model)


def test_a_cache_that_cannot_be_written_is_a_clear_error(tmp_path, monkeypatch, two_link):
    """(As root, a read-only folder can still be written: refuse the folder's making instead.)"""
    monkeypatch.setenv("SPACEGEN_CACHE", str(tmp_path / "cache"))

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / "cache"))

    monkeypatch.setattr(Path, "mkdir", refuse)
    with pytest.raises(SpacegenError, match=f"{tmp_path / 'cache'}.*Permission denied.*SPACEGEN_CACHE"):
        build.compile_shared(c_files(two_link.files))
    with pytest.raises(SpacegenError, match=f"{tmp_path / 'cache'}.*Permission denied.*SPACEGEN_CACHE"):
        build.compile_shared(c_files(two_link.files), fast=False)


def test_a_cache_path_with_spaces_and_non_ascii_letters_works(tmp_path, monkeypatch, two_link):
    monkeypatch.setenv("SPACEGEN_CACHE", str(tmp_path / "my cache é ü"))
    cm = build.load(two_link.model, two_link.files)
    assert str(cm.path).startswith(str(tmp_path / "my cache é ü"))
    assert np.allclose(neutral_acc(cm, two_link.model), [0, 0, 0, 0, 0, -9.81], atol=1e-12)


def test_the_cache_variable_takes_a_home_folder_and_relative_paths(tmp_path, monkeypatch):
    """``~`` is the home folder (not a folder named ``~``), a relative path is taken from the
    current folder once, so the library paths handed out stay valid after a chdir."""
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("SPACEGEN_CACHE", "~/sg-cache")
    assert build.cache_dir() == tmp_path / "home" / "sg-cache"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SPACEGEN_CACHE", "rel/cache")
    assert build.cache_dir() == tmp_path / "rel" / "cache"


# -- the cache key ---------------------------------------------------------------------------

def test_the_key_changes_with_the_c_the_compiler_and_the_flags(cache, two_link):
    files = c_files(two_link.files)
    base = build.compile_shared(files, fast=False).path
    changed = {**files, "two_link.c": files["two_link.c"] + "\n/* changed */\n"}
    assert build.compile_shared(changed, fast=False).path != base
    assert build.compile_shared(files, fast=False, opt="-O1").path != base
    assert build.compile_shared(files, fast=False, extra=["-DSPACEGEN_AUDIT_X"]).path != base
    if shutil.which("clang") and shutil.which("gcc"):
        assert build.compile_shared(files, cc="clang", fast=False).path != \
            build.compile_shared(files, cc="gcc", fast=False).path


def test_the_key_tells_one_flag_with_a_space_from_two_flags(cache, two_link):
    """``-DA=1 -DB`` as one argument defines A as ``1 -DB`` (B stays undefined); as two, A and
    B: two libraries, the second not the first's."""
    files = {**c_files(two_link.files),
             "which.c": "int which(void);\n#ifdef SPACEGEN_AUDIT_B\nint which(void) { return 2; }\n"
                        "#else\nint which(void) { return 1; }\n#endif\n"}
    one = build.compile_shared(files, fast=False, extra=["-DSPACEGEN_AUDIT_A=1 -DSPACEGEN_AUDIT_B"])
    two = build.compile_shared(files, fast=False, extra=["-DSPACEGEN_AUDIT_A=1", "-DSPACEGEN_AUDIT_B"])
    assert one.path != two.path
    assert one.flags != two.flags
    assert ctypes.CDLL(str(one.path)).which() == 1 and ctypes.CDLL(str(two.path)).which() == 2


# -- the compiler ----------------------------------------------------------------------------

@pytest.mark.parametrize("cc", ["/nonexistent/bin/cc", "no-such-compiler-here", "no-such-cc -m64"])
def test_a_cc_that_names_no_program_is_an_error_not_ignored(cache, monkeypatch, cc):
    """CC (or the ``cc`` argument) is the compiler asked for: one that is not found is an
    error naming it, not silently replaced by ``cc``."""
    monkeypatch.setenv("CC", cc)
    with pytest.raises(SpacegenError, match=f"CC={cc!r}"):
        build.find_compiler()
    monkeypatch.delenv("CC")
    with pytest.raises(SpacegenError, match=f"{cc!r}"):
        build.find_compiler(cc)
    assert build.find_compiler() == "cc" or build.find_compiler() in ("gcc", "clang")


def test_a_cc_with_words_of_its_own_is_run_with_them(cache, monkeypatch, two_link):
    """CC="ccache gcc" or "gcc -DX": the program and its words (as make takes CC); before,
    such a CC was dropped for plain cc, words and all."""
    if not shutil.which("gcc"):
        pytest.skip("no gcc")
    files = {**c_files(two_link.files), "which.c": "int which(void);\nint which(void) { return SPACEGEN_AUDIT_CC; }\n"}
    monkeypatch.setenv("CC", "gcc -DSPACEGEN_AUDIT_CC=7")
    lib = build.compile_shared(files, fast=False)
    assert ctypes.CDLL(str(lib.path)).which() == 7
    monkeypatch.setenv("CC", "gcc -DSPACEGEN_AUDIT_CC=8")
    assert ctypes.CDLL(str(build.compile_shared(files, fast=False).path)).which() == 8
    monkeypatch.setenv("CC", "gcc '-DSPACEGEN_AUDIT_CC=9")
    with pytest.raises(SpacegenError, match="not a command"):
        build.find_compiler()


def test_cc_names_the_compiler_used(cache, monkeypatch, two_link):
    if not shutil.which("clang"):
        pytest.skip("no clang")
    monkeypatch.setenv("CC", "clang")
    assert build.compile_shared(c_files(two_link.files), fast=False).cc == "clang"


def test_a_compiler_that_fails_silently_gives_its_command_and_exit_status(cache, two_link, tmp_path):
    with pytest.raises(SpacegenError, match=r"C compilation failed \(/bin/false, exit status 1\)"):
        build.compile_shared(c_files(two_link.files), cc="/bin/false")
    loud = script(tmp_path, "cc-stdout", 'echo "the error is on stdout"; exit 3\n')
    with pytest.raises(SpacegenError, match=r"exit status 3\).*\n.*the error is on stdout"):
        build.compile_shared(c_files(two_link.files), cc=loud, fast=False)
    assert not [p for p in cache.iterdir() if p.name != "probe"]


def test_the_self_test_s_compiler_failure_gives_its_exit_status_and_stdout(cache, two_link, tmp_path):
    loud = script(tmp_path, "cc-stdout", 'echo "the error is on stdout"; exit 3\n')
    with pytest.raises(SpacegenError, match=r"compiling two_link_selftest.c failed \(.*exit status 3\).*\n"
                                            r".*the error is on stdout"):
        build.compile_selftest(two_link.model, two_link.files, tmp_path / "st", cc=loud)


def test_a_compiler_that_writes_no_library_is_a_clear_error(cache, two_link):
    """/bin/true exits 0 and writes nothing: no entry without a library is cached."""
    with pytest.raises(SpacegenError, match=r"/bin/true.*wrote no library"):
        build.compile_shared(c_files(two_link.files), cc="/bin/true")
    assert not [p for p in cache.iterdir() if p.name != "probe"]


def test_a_compiler_that_cannot_be_started_is_a_clear_error(cache, two_link, tmp_path):
    broken = script(tmp_path, "cc-broken", "")
    Path(broken).write_text("#!/nonexistent/interpreter\n")
    with pytest.raises(SpacegenError, match=f"{broken}.*cannot be run"):
        build.compile_shared(c_files(two_link.files), cc=broken)
    assert not [p for p in cache.iterdir() if p.name != "probe"]


def test_a_probe_record_of_the_wrong_shape_is_probed_again(cache):
    flags = build.fast_flags("gcc")
    (record,) = (cache / "probe").iterdir()
    for bad in ({"cflags": "-march=native", "ldflags": []}, {"cflags": [1, 2], "ldflags": []}, [1, 2], "x"):
        record.write_text(json.dumps(bad))
        assert build.fast_flags("gcc") == flags
    assert json.loads(record.read_text()) == {"cflags": list(flags.cflags), "ldflags": list(flags.ldflags)}
    assert not [p.name for p in (cache / "probe").iterdir() if p.name.startswith(".")]


def test_a_probe_record_that_cannot_be_written_is_a_cache_error(cache):
    build.fast_flags("gcc")
    (record,) = (cache / "probe").iterdir()
    record.unlink()
    record.mkdir()
    with pytest.raises(SpacegenError, match=re.escape(f"{cache / 'probe'}: cannot write the spacegen cache there")):
        build.fast_flags("gcc")
    assert not [p.name for p in (cache / "probe").iterdir() if p.name.startswith(".")]


def test_a_failed_build_leaves_nothing_behind(cache, two_link):
    files = {**c_files(two_link.files), "bad.c": "int f(void) { return }\n"}
    with pytest.raises(SpacegenError, match="C compilation failed.*\n.*bad.c") as err:
        build.compile_shared(files)
    assert ".stage-" not in str(err.value) and "bad.c:1:" in str(err.value)
    assert not [p for p in cache.iterdir() if p.name != "probe"]
    assert not [p for p in (cache / "probe").iterdir() if p.name.startswith(".")]


def test_the_flags_recorded_are_those_of_the_command_line(cache, two_link, tmp_path):
    """A compiler that refuses -march=native for shared libraries only (the probe passes):
    the fast build fails, the plain one is kept, and its flags are the ones recorded."""
    log = tmp_path / "calls.log"
    cc = script(tmp_path, "cc-picky", f'echo "$@" >> "{log}"\n'
                'case " $* " in *" -shared "*" -march=native "*|*" -march=native "*" -shared "*) '
                'echo "no native here" >&2; exit 1;; esac\nexec gcc "$@"\n')
    lib = build.compile_shared(c_files(two_link.files), cc=cc)
    assert "-march=native" not in lib.flags and "-shared" in lib.flags
    last = log.read_text().splitlines()[-1].split()
    assert [f for f in last if f.startswith("-") and f != "-o"] == list(lib.flags)


def test_a_sources_cache_entry_that_is_a_file_is_generated_again(cache, two_link):
    """c_sources, as compile_shared: a damaged entry (here a file where its folder should be)
    is replaced, not an OSError."""
    files = build.c_sources(two_link.model)
    (entry,) = (cache / "sources").iterdir()
    shutil.rmtree(entry)
    entry.write_text("junk\n")
    said = []
    assert build.c_sources(two_link.model, said.append) == files
    assert entry.is_dir() and "damaged" in said[0]
    assert not [p.name for p in (cache / "sources").iterdir() if p.name.startswith(".")]
