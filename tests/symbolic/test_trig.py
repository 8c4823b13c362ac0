"""The trig-hoisting pass: the arguments in order of first use, the assignments they read
moved first, and the hoisted program computing what the original computes."""

import math

import pytest
import symengine as se

from generator.errors import SpacegenError
from generator.symbolic.program import Array
from generator.symbolic.trig import TRIG_COS, TRIG_SIN, hoist_trig


def _run(assigns, outputs, env):
    env = dict(env)
    for lhs, rhs in assigns:
        env[lhs] = float(rhs.subs(env))
    return env, [float(se.sympify(e).subs(env)) for e in outputs[0].symbols]


def test_the_trig_pass_keeps_the_values():
    q = se.symbols("q0:3")
    a, t0, b, c = se.symbols("a t0 b c")
    assigns = [(a, se.sin(q[0]) * se.cos(q[0])), (t0, q[1] + q[2]), (b, se.cos(t0) + a + t0), (c, 2 * b)]
    outs = (Array("y", (c, se.sin(q[2]))),)
    h = hoist_trig(assigns, outs)
    assert h.args == (q[0], t0, q[2])
    assert h.pre == [(t0, q[1] + q[2])] and h.pre_read_by_body() == {"t0"}
    vals = dict(zip(q, (0.3, -1.2, 2.5)))
    _, want = _run(assigns, outs, vals)
    env, _ = _run(h.pre, (Array("none", ()),), vals)
    for k, x in enumerate(h.args):
        env[se.Symbol(f"{TRIG_SIN}[{k}]")] = math.sin(float(x.subs(env)))
        env[se.Symbol(f"{TRIG_COS}[{k}]")] = math.cos(float(x.subs(env)))
    for _, rhs in h.assignments:
        assert not rhs.atoms(se.sin, se.cos)
    _, got = _run(h.assignments, h.outputs, env)
    assert got == pytest.approx(want, rel=1e-15, abs=0)


def test_no_trig_leaves_the_program_alone():
    x, t = se.symbols("x t")
    h = hoist_trig([(t, 2 * x)], (Array("y", (t,)),))
    assert h.args == () and h.pre == [] and h.assignments == [(t, 2 * x)]


def test_a_trig_argument_that_needs_another_trig_is_refused():
    x, t = se.symbols("x t")
    with pytest.raises(SpacegenError, match="depends on another sin or cos"):
        hoist_trig([(t, se.sin(x))], (Array("y", (se.cos(t),)),))
