"""What the tests share: the repository paths, the session's generated models, the
relative difference of two arrays and seeded random states.

The tests are a package (``tests``, with a subpackage per layer of ``generator``), so
their modules import these as ``from tests.conftest import ...``; the C compile and
sanitizer checks are in :mod:`tests.cbuild`.
"""

import functools
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
"""The repository root."""
DATA = ROOT / "tests" / "data"
"""The test models and input files."""


def pytest_addoption(parser):
    parser.addoption("--update-golden", action="store_true", default=False,
                     help="rewrite the checked-in files in generated/ instead of diffing them")


@pytest.fixture(scope="session")
def update_golden(request):
    return request.config.getoption("--update-golden")


SLOW_MODELS = ("gymnast", "random:21:12:g")
"""The models whose generation takes most of a run of the tests: the tests that generate them
are in the slow tier (``pytest -m "not slow"`` leaves them out)."""


def model_params(*names: str) -> list:
    """``names`` for ``pytest.mark.parametrize``, those of :data:`SLOW_MODELS` marked slow."""
    return [pytest.param(n, marks=pytest.mark.slow) if n in SLOW_MODELS else n for n in names]


@functools.lru_cache(maxsize=None)
def generated(name: str, real: str = "double"):
    """The pipeline's output (C in ``real``) for a bundled or test model, computed once per session.

    ``name``: a bundled model, a path, or ``random:SEED:BODIES:FLAGS`` (flags ``p``
    parametric, ``g`` gravity) for :func:`generator.model.random_tree.random_model`.
    """
    from generator.model import load_model
    from generator.model.random_tree import random_model
    from generator.pipeline import generate

    if name.startswith("random:"):
        _, seed, n, flags = name.split(":")
        model = random_model(int(seed), int(n), parametric="p" in flags, gravity="g" in flags)
    else:
        model = load_model(name)
    return generate(model, real=real, casadi=real == "double")


def rel(a, b) -> float:
    """``max |a - b| / max |b|`` over all entries (the denominator at least 1e-300)."""
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def states(model, seed: int, n: int, **kw) -> list:
    """``n`` random states of ``model`` from the seed (:func:`generator.reference.random_state`,
    which takes ``kw``)."""
    from generator import reference

    rng = np.random.default_rng(seed)
    return [reference.random_state(model, rng, **kw) for _ in range(n)]
