"""The project's error type keeps one problem a line across processes (Dask workers, the
pipeline's forked jobs): it comes back with its list, not as one joined message."""

import pickle
from concurrent.futures import ProcessPoolExecutor

import pytest

from generator.errors import ModelError, SpacegenError

PROBLEMS = ["m.toml: body #1 'arm', field 'mass': must be positive", "m.toml: body #2 'leg': unknown parent 'x'"]


def _raise(kind: type) -> None:
    raise kind(PROBLEMS)


@pytest.mark.parametrize("kind", [SpacegenError, ModelError])
def test_pickled_errors_keep_their_problems(kind):
    err = pickle.loads(pickle.dumps(kind(PROBLEMS)))
    assert type(err) is kind
    assert err.problems == PROBLEMS and str(err) == "\n".join(PROBLEMS)
    one = pickle.loads(pickle.dumps(kind("one line")))
    assert one.problems == ["one line"]


def test_an_error_raised_in_another_process_keeps_its_problems():
    with ProcessPoolExecutor(max_workers=1) as pool:
        with pytest.raises(ModelError) as info:
            pool.submit(_raise, ModelError).result()
    assert info.value.problems == PROBLEMS


def test_an_error_of_a_forked_pipeline_job_keeps_its_problems():
    from generator.pipeline import Forked

    with pytest.raises(ModelError) as info:
        Forked(lambda tell: _raise(ModelError), "a job").wait(lambda msg: None)
    assert info.value.problems == PROBLEMS
