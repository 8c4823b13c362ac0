import functools

import pytest


def pytest_addoption(parser):
    parser.addoption("--update-golden", action="store_true", default=False,
                     help="rewrite the checked-in files in generated/ instead of diffing them")


@pytest.fixture(scope="session")
def update_golden(request):
    return request.config.getoption("--update-golden")


@functools.lru_cache(maxsize=None)
def generated(name: str, real: str = "double"):
    """The pipeline's output for a bundled or test model (C in ``real``), computed once per session."""
    from generator.model import load_model
    from generator.model.random_tree import random_model
    from generator.pipeline import generate

    if name.startswith("random:"):
        _, seed, n, flags = name.split(":")
        model = random_model(int(seed), int(n), parametric="p" in flags, gravity="g" in flags)
    else:
        model = load_model(name)
    return generate(model, real=real, casadi=real == "double")
