"""Math text of the program form: symengine expressions written in the syntax that C
and Python share (``+ - * /``, parentheses, ``sin(x)``, float literals).

One :class:`Printer` writes each distinct expression once, as a template: the
assigned symbols and the functions are ``{name}`` fields, the array elements
(``q[3]``) ``{q[3]}`` fields.  A target fills the fields (:func:`renamer`): the
temporaries numbered in the order of each function's body, its names of the functions
(``sin`` in C, ``ca.sin`` in the CasADi module, ``math.sin`` in Python), and each
array's elements as it indexes them (:class:`Elements`: ``q[3]``, or ``q[3*N + s]``
in the component-major batch loops).

What is printed is what :func:`generator.symbolic.simplify.count_ops` counts: a sum's terms
joined by ``+`` and ``-``; a product as ``c*n1*n2/(d1*d2)`` (a coefficient of -1
is a sign, negative powers go to the one denominator); integer powers as repeated
products; ``x^(1/2)`` as ``sqrt``.  Terms and factors are ordered by their text,
so the output depends on the expressions only (not on hashing).  Each distinct
subexpression is printed once per printer.
"""

from __future__ import annotations

import re

import symengine as se

from generator.errors import SpacegenError

ADD, MUL, ATOM = 1, 2, 3
_HALF, _MHALF = se.Rational(1, 2), se.Rational(-1, 2)


INT_MAX = 2**31 - 1
"""The largest integer printed as an integer literal (C's int is at least 32 bits on spacegen's targets)."""


FLT_MAX = 3.4028234663852886e38
FLT_ROUNDS_TO_ZERO = 2.0 ** -150
"""The magnitudes that single precision cannot hold: above FLT_MAX, and at most half its
smallest subnormal (which rounds to zero; gcc and clang refuse such a literal)."""


def float_literal(x: float, suffix: str = "") -> str:
    """The shortest text that reads back as ``x`` in double (``1.0``, not ``1``), with
    ``suffix``.  With ``f`` (single precision) a value too small for float is written as
    ``0.0f`` (what the conversion gives), and one too large for it is an error."""
    s = repr(x)
    if s in ("inf", "-inf", "nan"):
        raise SpacegenError(f"non-finite constant {s} in generated code")
    if suffix == "f":
        if abs(x) > FLT_MAX:
            raise SpacegenError(f"the constant {s} is beyond the range of float (at most {FLT_MAX:.8g} in"
                                " magnitude): generate this model in double precision")
        if abs(x) <= FLT_ROUNDS_TO_ZERO:
            s = "0.0"
    if "e" not in s and "." not in s:
        s += ".0"
    return s + suffix


class Printer:
    """The template text of expressions, each printed once."""

    functions: dict[type, str] = {se.sin: "sin", se.cos: "cos", se.tan: "tan", se.asin: "asin", se.acos: "acos",
                                  se.atan: "atan", se.atan2: "atan2", se.exp: "exp", se.log: "log", se.Abs: "fabs"}
    sqrt = "sqrt"
    pow = "pow"
    suffix = ""
    """The suffix of every floating literal (``f`` for single precision C)."""

    def __init__(self):
        self._memo: dict = {}
        self._layout: dict = {}

    def __call__(self, e) -> str:
        return self.text(se.sympify(e))[0]

    def sort_key(self, e) -> str:
        """What terms, factors and trig arguments are ordered by: the text with each array
        element written as it is (``q[3]``, not the field ``{q[3]}``), so that the order is
        the same whatever a target makes of the elements."""
        return self._entry(se.sympify(e))[2]

    def print_all(self, functions) -> None:
        """Print every expression of some functions (:class:`~generator.program.Function`)."""
        for fn in functions:
            for _, rhs in fn.assignments:
                self.text(rhs)
            for a in fn.outputs:
                for e in a.symbols:
                    self.text(se.sympify(e))

    def layout(self, e: se.Basic):
        """How a sum or a product is written, for those that compute what the text does:
        a sum's terms ``[(negative, magnitude), ...]`` in order (:meth:`add_terms`), a
        product's ``(negative, coefficient or None, numerator, denominator)`` with the
        factors in order (:meth:`mul_parts`)."""
        r = self._layout.get(e)
        if r is None:
            self._memo.pop(e, None)
            self.text(e)
            r = self._layout[e]
        return r

    def text(self, e: se.Basic) -> tuple[str, int]:
        """(text, precedence) of ``e``."""
        return self._entry(e)[:2]

    def _entry(self, e: se.Basic) -> tuple[str, int, str]:
        r = self._memo.get(e)
        if r is None:
            r = self._memo[e] = self._print(e)
        return r

    def _pair(self, e: se.Basic) -> tuple[str, str]:
        t, _, k = self._entry(e)
        return t, k

    def number(self, x: se.Basic) -> str:
        """A non-negative number: an integer that fits a C ``int`` as one, else a real literal."""
        if x.is_Integer:
            v = int(x)
            return str(v) if v <= INT_MAX else float_literal(float(v), self.suffix)
        return float_literal(float(x), self.suffix)

    def _print(self, e: se.Basic) -> tuple[str, int, str]:
        """(text, precedence, sort key) of ``e``."""
        if e.is_Symbol:
            name = e.name
            field = "{" + name + "}"
            return field, ATOM, (name if "[" in name else field)
        if e.is_Number:
            if e.is_negative:
                t = "-" + self.number(-e)
                return t, ADD, t
            t = self.number(e)
            return t, ATOM, t
        if e.is_Add:
            return self._add(e)
        if e.is_Mul:
            return self._mul(e)
        if e.is_Pow:
            return self._pow(e)
        name = self.functions.get(type(e))
        if name is None:
            raise SpacegenError(f"no {type(self).__name__} translation for {type(e).__name__}()")
        return _with(_cat("{" + name + "}(", _join(", ", [self._pair(a) for a in e.args]), ")"), ATOM)

    def _paren(self, e: se.Basic, prec: int) -> tuple[str, str]:
        t, p, k = self._entry(e)
        return (t, k) if p > prec else ("(" + t + ")", "(" + k + ")")

    def add_terms(self, e: se.Basic) -> list[tuple[bool, tuple[str, str], se.Basic]]:
        """The terms of a sum as written: (negative, (text, sort key), magnitude), positive
        ones first, each group by sort key.  A magnitude may be a sum (symengine keeps
        ``a - (b + c)``), written in parentheses."""
        terms = []
        for t in e.args:
            neg = t.is_negative if t.is_Number else t.is_Mul and t.args[0].is_Number and t.args[0].is_negative
            m = -t if neg else t
            terms.append((neg, self._paren(m, ADD), m))
        terms.sort(key=lambda x: (x[0], x[1][1]))
        return terms

    def mul_parts(self, args) -> tuple[bool, se.Basic | None, list, list]:
        """A product as written, ``[-]c*n1*n2/(d1*d2)``: (negative, the coefficient's
        magnitude or None, numerator factors, denominator factors), factors as
        ((text, sort key), expression) by sort key.  An integer power is written as a
        product of its base: spliced into the numerator's (``c*x*x``), in parentheses in
        the denominator (``1.0/(x*x)``)."""
        c = args[0] if args[0].is_Number else None
        factors = args[1:] if c is not None else args
        num, den = [], []
        for f in factors:
            if f.is_Pow:
                b, x = f.args
                if x.is_Number and x.is_negative:
                    d = b if float(x) == -1.0 else se.Pow(b, -x)
                    den.append((self._paren(d, MUL), d))
                    continue
                if x.is_Integer:
                    num.append((self._pair(f), f))
                    continue
            num.append((self._paren(f, MUL), f))
        num.sort(key=lambda x: x[0][1])
        den.sort(key=lambda x: x[0][1])
        neg = c is not None and c.is_negative
        if neg:
            c = -c
        return neg, (c if c is not None and float(c) != 1.0 else None), num, den

    def _add(self, e: se.Basic) -> tuple[str, int, str]:
        terms = self.add_terms(e)
        self._layout[e] = [(neg, m) for neg, _, m in terms]
        neg, first, _ = terms[0]
        out = ["-" if neg else "", first]
        for neg, t, _ in terms[1:]:
            out.append(" - " if neg else " + ")
            out.append(t)
        return _with(_cat(*out), ADD)

    def _mul(self, e: se.Basic) -> tuple[str, int, str]:
        neg, c, num, den = self.mul_parts(e.args)
        self._layout[e] = neg, c, [f for _, f in num], [f for _, f in den]
        num = [t for t, _ in num]
        if c is not None:
            num.insert(0, self.number(c))
        text = _join("*", num) if num else "1.0" + self.suffix
        if den:
            d = [t for t, _ in den]
            text = _cat(text, "/", d[0] if len(d) == 1 else _cat("(", _join("*", d), ")"))
        return _with(_cat("-" if neg else "", text), MUL)

    def _pow(self, e: se.Basic) -> tuple[str, int, str]:
        b, x = e.args
        if x.is_Integer:
            k = int(x)
            base = self._paren(b, MUL)
            if k > 0:
                return _with(_join("*", [base] * k), MUL)
            one = "1.0" + self.suffix + "/"
            return _with(_cat(one, base if k == -1 else _cat("(", _join("*", [base] * -k), ")")), MUL)
        if x == _HALF:
            return _with(_cat("{" + self.sqrt + "}(", self._pair(b), ")"), ATOM)
        if x == _MHALF:
            return _with(_cat("1.0" + self.suffix + "/{" + self.sqrt + "}(", self._pair(b), ")"), MUL)
        return _with(_cat("{" + self.pow + "}(", self._pair(b), ", ", self._pair(x), ")"), ATOM)


def _cat(*pieces) -> tuple[str, str]:
    """(text, sort key) of pieces written one after the other: a piece is the same in
    both (str) or a (text, sort key) pair."""
    return ("".join(p if isinstance(p, str) else p[0] for p in pieces),
            "".join(p if isinstance(p, str) else p[1] for p in pieces))


def _join(sep: str, pieces) -> tuple[str, str]:
    out = []
    for k, p in enumerate(pieces):
        if k:
            out.append(sep)
        out.append(p)
    return _cat(*out)


def _with(pair: tuple[str, str], prec: int) -> tuple[str, int, str]:
    return pair[0], prec, pair[1]


def function_names(prefix: str, **special: str) -> dict[str, str]:
    """The printer's function names with ``prefix`` (``{"sin": "ca.sin", ...}``), the
    ``special`` ones as given: a target's part of a :func:`renamer` map."""
    out = {n: prefix + n for n in [*Printer.functions.values(), Printer.sqrt, Printer.pow]}
    out.update(special)
    return out


class Elements:
    """How a target writes the elements of one array, the ``{name[k]}`` fields of the
    template text: ``name[k]``; with ``stride`` and ``lane``, element k of one state of
    a component-major array, ``name[k*stride + lane]`` (``name[lane]``, ``name[stride +
    lane]`` for k = 0, 1)."""

    def __init__(self, name: str, stride: str = "", lane: str = ""):
        self.name, self.stride, self.lane = name, stride, lane

    def __getitem__(self, k) -> str:
        if not self.stride:
            return self.name + "[" + str(k) + "]"
        k = int(k)
        if k == 0:
            return self.name + "[" + self.lane + "]"
        scaled = self.stride if k == 1 else str(k) + "*" + self.stride
        return self.name + "[" + scaled + " + " + self.lane + "]"

    def __format__(self, spec: str) -> str:
        return self.name


def element(name: str, k: int) -> str:
    """The template text of element k of the array ``name`` (what a target writes a store to)."""
    return "{" + name + "[" + str(k) + "]}"


class _Fields(dict):
    def __missing__(self, key):
        return Elements(key)


def renamer(names: dict[str, str | Elements]):
    """Template text -> text, each ``{field}`` filled from ``names``: a name, or the
    :class:`Elements` of an array (a field not in ``names`` is its own name, an array
    element ``name[k]``)."""
    fields = _Fields(names)
    return lambda text: text.format_map(fields)


_BREAK = re.compile(r" (?=[+-] )")
"""Where a long statement may be broken: the space before a binary ``+`` or ``-``."""


def wrap(head: str, text: str, tail: str = ";", width: int = 120, indent: str = "        ") -> str:
    """``text`` after ``head`` broken before ``+``/``-`` (the least nested one that
    fits), so that no line of ``head + text + tail`` exceeds ``width``; the
    continuation lines start with ``indent``."""
    if len(head) + len(text) + len(tail) <= width:
        return text
    depth, last, breaks = 0, 0, []   # (position of the space before the operator, paren depth)
    for m in _BREAK.finditer(text):
        k = m.start()
        depth += text.count("(", last, k) - text.count(")", last, k)
        last = k
        breaks.append((k, depth))
    lines, start, room = [], 0, width - len(head)
    while len(text) - start + len(tail) > room:
        fits = [(d, -k) for k, d in breaks if start < k and k - start <= room]
        if not fits:
            later = [k for k, _ in breaks if k > start]
            if not later:
                break
            cut = later[0]
        else:
            cut = -min(fits)[1]
        lines.append(text[start:cut])
        start = cut + 1
        room = width - len(indent)
    lines.append(text[start:])
    return ("\n" + indent).join(lines)
