"""parameter_problems: parameter values in place of the defaults are held to the rules a
model file with those defaults is held to (model_from_dict, independently)."""

import copy
import itertools

import pytest

from generator.errors import ModelError
from generator.model import model_from_dict, parameter_problems

MODEL = {
    "name": "pp",
    "parameters": {"m2": 2.0, "iz": 0.05, "ax": 1.0, "L": 0.3},
    "body": [
        {"name": "trunk", "mass": 10.0, "com": [0.0, 0.0, 0.0], "inertia": [1.0, 1.2, 0.9, 0.0, 0.0, 0.0]},
        {"name": "arm", "parent": "trunk", "xyz": [0.1, 0.0, "L"],
         "joints": [{"name": "q1", "type": "revolute", "axis": ["ax", 0.0, 0.0]}],
         "mass": "m2", "com": [0.0, 0.0, -0.25], "inertia": [0.08, 0.07, "iz", 0.0, 0.0, 0.0]},
    ],
}

VALUES = {"m2": [2.0, 0.0, -1.0, 1e13, float("nan")], "iz": [0.05, -0.05, 0.2, float("inf")],
          "ax": [1.0, 0.0, -2.0], "L": [0.3, 1e9]}


def loads(p) -> bool:
    data = copy.deepcopy(MODEL)
    data["parameters"] = dict(zip(MODEL["parameters"], p))
    try:
        model_from_dict(data)
    except ModelError:
        return False
    return True


@pytest.mark.parametrize("p", list(itertools.product(*VALUES.values())))
def test_the_values_break_a_rule_exactly_when_a_model_file_with_them_is_refused(p):
    model = model_from_dict(MODEL)
    problems = parameter_problems(model, p)
    assert (problems == []) == loads(p), (p, problems)


def test_each_problem_names_the_body_field_and_values():
    model = model_from_dict(MODEL)
    assert parameter_problems(model, [-1.0, 0.05, 1.0, 0.3]) == [
        "body 'arm', field 'mass': must be positive, got -1.0 (parameter m2 = -1.0)"]
    (inertia,) = parameter_problems(model, [2.0, 0.2, 1.0, 0.3])
    assert inertia.startswith("body 'arm', field 'inertia': breaks the triangle inequality") \
        and inertia.endswith("(parameters iz = 0.2)")
    assert parameter_problems(model, [2.0, 0.05, 0.0, 0.3]) == [
        "joint 'q1', field 'axis': is zero (parameters ax = 0.0)"]
    assert parameter_problems(model, [float("nan"), 0.05, 1.0, 0.3]) == ["parameter 'm2' must be finite, got nan"]
    (scale,) = parameter_problems(model, [2.0, 0.05, 1.0, 1e9])
    assert scale.startswith("model, with the parameters m2 = 2.0, iz = 0.05, ax = 1.0, L = 1000000000.0: ") \
        and "at the neutral pose" in scale
    assert parameter_problems(model, [1.0]) == ["model 'pp' has 4 parameters, 1 values were given"]
