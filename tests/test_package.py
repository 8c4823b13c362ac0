"""The package's shape: its layers (import-linter's contracts in pyproject.toml), no import
cycle among its modules (imports inside functions included), and a wheel that works
without the source tree."""

from __future__ import annotations

import os
import pkgutil
import re
import subprocess
import sys
import sysconfig
import tomllib
from pathlib import Path

import grimp
import pytest
from importlinter import cli as importlinter_cli

import generator
from tests import cbuild
from tests.conftest import ROOT


def test_import_linter_contracts_are_kept(monkeypatch):
    monkeypatch.chdir(ROOT)
    assert importlinter_cli.lint_imports(no_cache=True, no_logo=True) == 0


def _layers() -> list[set[str]]:
    """The layers of the import-linter contract in pyproject.toml, from the top."""
    contracts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]
    (layers,) = [c["layers"] for c in contracts if c["type"] == "layers"]
    return [{m.strip() for m in layer.split("|")} for layer in layers]


def test_every_module_of_the_package_is_in_a_layer():
    modules = {f"generator.{m.name}" for m in pkgutil.iter_modules(generator.__path__)}
    named = set().union(*_layers())
    assert modules - named == set(), "not in a layer of the import-linter contract"
    assert named - modules == set(), "in the contract, not in the package"


def test_the_package_doc_lists_the_layers_of_the_contract():
    items = re.split(r"\n\d+\. ", generator.__doc__.split("From the top:", 1)[1])[1:]
    assert [set(re.findall(r":mod:`(generator\.\w+)`", item)) for item in items] == _layers()


def _cycle(graph) -> list[str] | None:
    """One import cycle among the modules of ``graph`` (every import, also inside functions)."""
    state: dict[str, int] = {}
    for start in sorted(graph.modules):
        if start in state:
            continue
        stack = [(start, iter(sorted(graph.find_modules_directly_imported_by(start))))]
        path = [start]
        state[start] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif nxt not in state:
                state[nxt] = 1
                path.append(nxt)
                stack.append((nxt, iter(sorted(graph.find_modules_directly_imported_by(nxt)))))
    return None


def test_no_import_cycles():
    graph = grimp.build_graph("generator", include_external_packages=False, exclude_type_checking_imports=True)
    cycle = _cycle(graph)
    assert cycle is None, " -> ".join(cycle)


def test_cycle_finder_finds_a_cycle():
    class Graph:
        modules = {"a", "b", "c"}

        def find_modules_directly_imported_by(self, m):
            return {"a": {"b"}, "b": {"c"}, "c": {"a"}}[m]

    assert _cycle(Graph()) == ["a", "b", "c", "a"]


@pytest.mark.slow
def test_wheel_installs_and_generates_without_the_source_tree(tmp_path):
    """Build the wheel, install it (no deps) into a fresh venv that borrows this one's
    dependencies, then generate two_link in another folder and compile the C."""
    wheels = tmp_path / "wheels"
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                          "-w", str(wheels), str(ROOT)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    (wheel,) = wheels.glob("spacegen-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    # this venv's packages, appended after the fresh venv's own (a plain path: its .pth files are not run,
    # so the editable install of the checkout is not seen)
    Path(site, "borrowed.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    res = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q",
                          str(wheel)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["SPACEGEN_CACHE"] = str(tmp_path / "cache")
    where = subprocess.run([str(py), "-c", "import generator; print(generator.__file__)"], cwd=work, env=env,
                           capture_output=True, text=True)
    assert where.returncode == 0, where.stderr
    assert Path(where.stdout.strip()).is_relative_to(venv), where.stdout
    res = subprocess.run([str(venv / "bin" / "spacegen"), "generate", "two_link", "-o", "out"], cwd=work,
                         env=env, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    cbuild.compile_clean("gcc", ["out/two_link.c", "out/two_link_integrators.c"], cwd=work)


def test_generation_cache_key_covers_every_module_and_template(tmp_path):
    import shutil

    from generator.build.cache import generator_digest, tree_digest
    from generator.emit.base import template_root

    pkg, tpl = tmp_path / "generator", tmp_path / "templates"
    shutil.copytree(ROOT / "generator", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(template_root(), tpl)
    base = tree_digest([pkg, tpl])
    assert base == generator_digest()      # the installed package is this checkout
    (pkg / "emit" / "new_stage.py").write_text("X = 1\n")
    added = tree_digest([pkg, tpl])
    assert added != base
    (pkg / "emit" / "new_stage.py").write_text("X = 2\n")
    assert tree_digest([pkg, tpl]) not in (base, added)
    (pkg / "emit" / "new_stage.py").unlink()
    assert tree_digest([pkg, tpl]) == base
    (tpl / "c" / "source.c.jinja").write_text((tpl / "c" / "source.c.jinja").read_text() + "\n")
    assert tree_digest([pkg, tpl]) != base
