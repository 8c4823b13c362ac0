"""The simplified program form and its printed text: no redundancy left after CSE
(copies, repeated expressions, uncombined like terms, ``x - x``), operation counts
that never rise from stage to stage, and the layout of the generated C."""

import math
import re
from pathlib import Path

import pytest
import symengine as se
from hypothesis import example, given, settings
from hypothesis import strategies as st

from generator.emit import printer
from generator.emit.numpy import NAMES as MATH_NAMES
from generator.symbolic.program import Array, Function, input_array, is_copy
from generator.symbolic.simplify import STAGES, count_expr, propagate_copies, pythagoras
from tests.conftest import generated, model_params

ROOT = Path(__file__).resolve().parents[1]
MODELS = ["two_link", "gymnast", "random:3:8:pg", "random:21:12:g"]


@pytest.fixture(scope="module", params=model_params(*MODELS))
def gen(request):
    return generated(request.param)


def _sums(e):
    """Every sum in ``e``."""
    if e.is_Atom:
        return
    if e.is_Add:
        yield e
    for a in e.args:
        yield from _sums(a)


def _rest(t):
    """A term without its numeric coefficient."""
    if t.is_Mul and t.args[0].is_Number:
        return se.Mul(*t.args[1:])
    return se.Integer(1) if t.is_Number else t


def _linear_terms(s):
    """The terms of a sum, those of a scaled sum in it (``c*(a + b)``) taken apart."""
    for t in s.args:
        if t.is_Mul and len(t.args) == 2 and t.args[0].is_Number and t.args[1].is_Add:
            yield from (t.args[0] * u for u in _linear_terms(t.args[1]))
        else:
            yield t


def test_no_copies_or_repeated_expressions(gen):
    for fn in gen.functions.values():
        seen = {}
        for lhs, rhs in fn.assignments:
            assert not is_copy(rhs), (fn.name, lhs, rhs)
            assert rhs not in seen, (fn.name, lhs, seen.get(rhs), rhs)
            seen[rhs] = lhs


def test_like_terms_are_merged(gen):
    """No sum holds two terms that differ by their coefficient only (``a - a``,
    ``0.2*t + 0.3*t``), also across a factored coefficient (``a + 0.5*(a + b)``)."""
    for fn in gen.functions.values():
        for lhs, rhs in fn.assignments:
            for s in _sums(rhs):
                rests = [_rest(t) for t in _linear_terms(s)]
                assert len(set(rests)) == len(rests), (fn.name, lhs, s)


def test_counts_never_rise(gen):
    for name, stages in gen.stages.items():
        flops = [ops.flops for _, ops in stages]
        assert flops == sorted(flops, reverse=True), (name, list(stages))
        assert [label for label, _ in stages] == ["expanded node by node", *STAGES]
        assert stages[-1][1] == gen.ops[name]


def test_counts_are_what_the_c_computes(gen):
    """The count of each function is the number of operators in its C body, with the sin and cos
    of the hoisted trig block."""
    src = gen.files[f"{gen.model.name}.c"]
    for name, ops in gen.ops.items():
        body = src[src.index(f"void {gen.model.name}_{name}("):]
        body = body[body.index("{") + 1:body.index("\n}\n")]
        body = re.sub(r"\(void\)\w+;", "", body)
        body = re.sub(r"\w+\[\d+\]", "v", body)          # indices are not operations
        body = re.sub(r"\d\.?\d*e-(\d+)", "1.0", body)   # nor exponent signs
        rhs = re.sub(r"\s+", " ", " ".join(line.split("=", 1)[1] for line in body.split(";") if "=" in line))
        binary_minus = len(re.findall(r"[\w)] - ", rhs))
        assert rhs.count(" + ") + binary_minus == ops.add, name
        assert rhs.count("*") == ops.mul, name
        assert rhs.count("/") == ops.div, name
        assert rhs.count("sqrt(") == ops.sqrt, name
        # the trig is hoisted: one sincos of each argument, SPACEGEN_SINCOS(n, x, s, c)
        hoisted = re.findall(r"SPACEGEN_SINCOS\((\d+),", body)
        assert len(re.findall(r"\b(sin|cos)\(", rhs)) + 2 * sum(map(int, hoisted)) == ops.trig, name


def test_temporaries_numbered_in_order(gen):
    """In each C function, t0, t1, ... in the order they are assigned, each used after."""
    src = gen.files[f"{gen.model.name}.c"]
    for name in gen.functions:
        body = src[src.index(f"void {gen.model.name}_{name}("):]
        body = body[:body.index("\n}\n")]
        assigned = [int(k) for k in re.findall(r"const double t(\d+) =", body)]
        assert assigned == list(range(len(assigned))), name
        defined = {int(m.group(1)): m.start() for m in re.finditer(r"const double t(\d+) =", body)}
        first_use: dict[int, int] = {}
        for m in re.finditer(r"\bt(\d+)\b(?! =)", body):
            first_use.setdefault(int(m.group(1)), m.start())
        for k, at in first_use.items():
            assert at > defined[k], (name, k)


def test_no_line_over_120_characters(gen):
    """Generated C and headers (long sums broken before an operator, long prototypes one
    parameter a line, long name lists continued)."""
    for fname, text in gen.files.items():
        if fname.endswith((".c", ".h")):
            long_lines = [line for line in text.splitlines() if len(line) > 120]
            assert not long_lines, (fname, long_lines[:3])


def test_copy_propagation_merges_and_cancels():
    t = se.symbols("t0:6")
    x = input_array("x", 2)
    x0, x1 = x.symbols
    fn = Function("f", (x,), (Array("y", (t[5], t[4])),), [
        (t[0], x0),                    # a copy
        (t[1], -t[0]),                 # the negation of one
        (t[2], x0 * x1),
        (t[3], x1 * x0),               # the same expression again
        (t[4], 0.5 * (t[2] - t[3]) + t[1] * x1),   # zero, once t3 is t2
        (t[5], 2 * t[2] + t[3] * 3 + t[0] + t[1]),
    ])
    out = propagate_copies(fn)
    assert [lhs for lhs, _ in out.assignments] == [t[2], t[4], t[5]]
    assert dict(out.assignments)[t[4]] == -x0 * x1
    assert dict(out.assignments)[t[5]] == 5 * t[2]
    assert out.outputs[0].symbols == (t[5], t[4])
    assert out.free_symbols() == set()


def test_pythagoras():
    s, c, k, y = se.symbols("s c k y")
    assert pythagoras(k * s ** 2 + k * c ** 2 + y, {s: c}) == k + y
    assert pythagoras(2 * s ** 2 + 2 * c ** 2, {s: c}) == 2
    assert pythagoras(2 * s ** 2 + 3 * c ** 2, {s: c}) == 2 * s ** 2 + 3 * c ** 2
    assert pythagoras(y * (s ** 2 + c ** 2), {s: c}) == y


_x, _y, _z = se.symbols("x y z")
_leaves = st.sampled_from([_x, _y, _z, se.Integer(2), se.Integer(-3), se.Rational(1, 3), se.RealDouble(0.25)])


def _safely(f):
    """``f`` of the arguments, or the first argument where symengine refuses (sin of an
    infinity made by 0**-1)."""
    def g(args):
        try:
            r = f(*args)
        except RuntimeError:
            return args[0]
        return r if not r.has(se.zoo) and not r.has(se.nan) else args[0]
    return g


def _expressions():
    return st.recursive(_leaves, lambda inner: st.one_of(
        st.tuples(inner, inner).map(_safely(lambda a, b: a + b)),
        st.tuples(inner, inner).map(_safely(lambda a, b: a - b)),
        st.tuples(inner, inner).map(_safely(lambda a, b: a * b)),
        st.tuples(inner, st.integers(-3, 3)).map(_safely(lambda a, k: a ** k)),
        st.tuples(inner).map(_safely(se.sin)),
        st.tuples(inner).map(_safely(lambda a: se.sqrt(a * a + 1))),
        st.tuples(inner, inner).map(_safely(lambda a, b: a / (b * b + 1)))), max_leaves=12)


@settings(max_examples=300, deadline=None, derandomize=True, database=None)
@given(_expressions())
@example(se.RealDouble(1.0) * _x)
def test_printed_text_computes_the_expression(e):
    """The printer's text, as Python, equals symengine's value of the expression, and
    the operations it writes are the ones counted."""
    vals = {_x: 0.7, _y: -1.3, _z: 2.1}
    try:
        want = float(e.xreplace({k: se.RealDouble(v) for k, v in vals.items()}))
    except (RuntimeError, ValueError, ZeroDivisionError, OverflowError):
        return
    if not math.isfinite(want) or abs(want) > 1e12:
        return
    text = printer.renamer(MATH_NAMES)(printer.Printer()(e))
    try:
        got = eval(text, {"math": math}, {"x": 0.7, "y": -1.3, "z": 2.1})
    except (ZeroDivisionError, OverflowError):
        return
    assert abs(got - want) <= 1e-9 * max(1.0, abs(want)), (e, text)
    ops = count_expr(e)
    binary_minus = len(re.findall(r"[\w)] - ", text))
    assert text.count(" + ") + binary_minus == ops.add, (e, text)
    assert text.count("*") == ops.mul and text.count("/") == ops.div, (e, text)


def test_deterministic_printing_across_processes(tmp_path):
    """The same expression prints the same whatever the hash seed (the C depends on it)."""
    import os
    import subprocess
    import sys

    code = ("import symengine as se; from generator.emit.printer import Printer; "
            "x = se.symbols('a0:12'); e = sum((k + 1) * x[k] * x[(k * 5) % 12] for k in range(12)); "
            "print(Printer()(e - se.sin(x[3]) * x[1] / (x[2] + x[7])))")
    outs = set()
    for seed in ("0", "77"):
        res = subprocess.run([sys.executable, "-c", code], env=dict(os.environ, PYTHONHASHSEED=seed),
                             capture_output=True, text=True, cwd=ROOT)
        assert res.returncode == 0, res.stderr
        outs.add(res.stdout)
    assert len(outs) == 1
