"""Rules every emit target keeps: a function reading a symbol that is not an input is refused
(PyDy's rule), and array elements are written by the target's indexer, not by rewriting text."""

import pytest
import symengine as se

from generator.emit import c as emit_c
from generator.emit import casadi as emit_casadi
from generator.emit import printer
from generator.emit.numpy import lambdify_function
from generator.errors import SpacegenError
from generator.model import load_model
from generator.symbolic.program import Array, Function, input_array

TARGETS = {
    "c": lambda model, fn: emit_c.render(model, {fn.name: fn}),
    "casadi": lambda model, fn: emit_casadi.render_module(model, {**dict.fromkeys(emit_casadi.EXPRESSION_FUNCTIONS, fn),
                                                                  fn.name: fn}),
    "numpy": lambda model, fn: lambdify_function(fn),
}


def _stray(where: str) -> Function:
    """``out = q[0]*x`` with x neither an input nor assigned, read by an assignment or by an output."""
    x, t = se.Symbol("x"), se.Symbol("t_stray")
    q = input_array("q", 1)
    if where == "assignment":
        return Function("bad", (q,), (Array("out", (t * q.symbols[0],)),), [(t, q.symbols[0] + x)])
    return Function("bad", (q,), (Array("out", (q.symbols[0] * x,)),), [])


@pytest.mark.parametrize("where", ["assignment", "output"])
@pytest.mark.parametrize("target", sorted(TARGETS))
def test_a_symbol_that_is_not_an_input_is_refused(target, where):
    with pytest.raises(SpacegenError, match=r"function bad uses symbols that are not inputs: x$"):
        TARGETS[target](load_model("two_link"), _stray(where))


def test_the_refusal_names_the_model_file():
    model = load_model("two_link")
    with pytest.raises(SpacegenError) as err:
        emit_c.render(model, {"bad": _stray("output")})
    assert str(err.value).startswith(f"{model.source}: ")


def test_array_elements_are_written_by_the_targets_indexer():
    """One template text, two layouts: ``q[k]`` and component k of state s, ``q[k*N + s]``;
    the order of the terms is the same in both."""
    q = [se.Symbol(f"q[{k}]") for k in range(3)]
    e = q[2] * q[0] + q[1]
    pr = printer.Printer()
    scalar = printer.renamer({})(pr(e))
    batch = printer.renamer({"q": printer.Elements("q", "N", "s")})(pr(e))
    assert scalar == "q[0]*q[2] + q[1]"
    assert batch == "q[s]*q[2*N + s] + q[N + s]"
