"""bioMod (biorbd, bioptim) import and export.

The bioMod text format is read by our own parser (:func:`parse_biomod`):
segments with ``parent``, ``RT`` (as a matrix, or as Euler angles, a sequence
and a translation), ``translations`` and ``rotations``, ``mass``, ``com`` and
``inertia``; numbers may be arithmetic with ``pi`` and ``$variables``.
Everything else (markers, meshes, ranges, contacts, muscles...) is skipped
and listed in the warnings; an unknown keyword is an error.

Import: the root segment's six degrees of freedom (translations x, y, z and
rotations about x, y, z, in any order) are the free flight of our trunk;
every other segment's translations then rotations are its joint axes, applied
in order at its RT origin.  Massless (virtual) segments are merged as
:func:`generator.model.tree.fold_massless` describes.

Export: the trunk is a root segment ``translations xyz``, ``rotations xyz`` (or
another Tait-Bryan sequence, ``root_rotations``);
each body is a segment with RT = its placement; joint axes that one segment
cannot hold (a general axis, a negative one, a translation after a rotation,
an axis used twice) get massless virtual segments around them.  The joint
names ride along in ``// spacegen: joints ...`` comment lines, which our
importer reads back.  biorbd's generalized coordinates are then the six root
coordinates, followed by our joint coordinates in model order.

The conversions between our trunk state and biorbd's root coordinates are in
:mod:`generator.interop.biorbd`.
"""

from __future__ import annotations

import ast
import math
import operator
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from generator import algebra as A
from generator.errors import ModelError
from generator.model import DEFAULT_GRAVITY, Model, chain
from generator.model.names import comment_text, fresh_names, short_repr
from generator.model.tree import ImportResult, JointSpec, Node, build, fold_massless, number_text
from generator.rotations import check_sequence, euler_matrix, project_rotation

LETTERS = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}

# Segment keywords that we read past, with their number of values (None: one
# token; "dofs": two per degree of freedom).
SKIPPED_SEGMENT_KEYS = {
    "ranges": "dofs", "rangesq": "dofs", "rangesqdot": "dofs", "rangesqddot": "dofs",
    "mesh": 3, "meshfile": None, "meshcolor": 3, "meshscale": 3, "meshrt": "rt", "patch": 3,
    "externalforceindex": 1, "forceplate": 1, "jointdampings": "dof",
}
SKIPPED_SEGMENT_WHAT = {
    "ranges": "ranges", "rangesq": "ranges", "rangesqdot": "ranges", "rangesqddot": "ranges",
    "mesh": "meshes", "meshfile": "meshes", "meshcolor": "meshes", "meshscale": "meshes",
    "meshrt": "meshes", "patch": "meshes", "externalforceindex": "external force indices",
    "forceplate": "external force indices", "jointdampings": "joint dampings",
}


# ----------------------------------------------------------------------------- parser

UNNAMED_BLOCKS = frozenset({"loopconstraint"})
"""Blocks that biorbd reads without a name: the skipped ones are listed by their line."""

HEADER_FLAGS = ("root_actuated", "external_forces")
"""Top-level keywords of one 0/1 value that biorbd reads (bioptim's example models have
them): they say nothing about the body, and are skipped with a warning."""

GROUND_NAMES = ("root", "base")
"""Parent names that mean the ground when no segment has them: biorbd's ``root``, and the
``base`` of the models converted from OpenSim (biorbd itself hangs a segment whose parent
it does not know from the ground, which spacegen does not do for other names)."""

MAX_OPERATORS = 100
"""The most operators and parentheses in one bioMod number: far more than a hand-written
expression needs, and far from the depth where Python's parser gives up."""

DIRECTIVE = "\0spacegen"
"""The token that stands for a ``// spacegen: ...`` comment line (its text is the next token)."""

@dataclass
class Segment:
    name: str
    line: int
    parent: str | None = None
    rt: np.ndarray = field(default_factory=lambda: np.eye(4))
    translations: str = ""
    rotations: str = ""
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    joint_names: list[str] | None = None
    skipped: set[str] = field(default_factory=set)

    @property
    def ndof(self) -> int:
        return len(self.translations) + len(self.rotations)


@dataclass
class BioMod:
    """A parsed bioMod file."""

    version: int | None
    gravity: tuple[float, float, float] | None
    segments: list[Segment]
    name: str | None
    warnings: list[str]


def _lines_and_comments(text: str, source: str):
    """(line number, code, text of its // comment or None) for each line, with ``/* ... */``
    blocks removed: one pass, so that a ``/*`` inside a ``//`` comment (or a ``//`` inside a
    block) is only comment text, as biorbd reads it."""
    out = []
    in_block = None   # line where the open block comment began
    for lineno, line in enumerate(text.splitlines(), 1):
        code, comment, k = [], None, 0
        while k < len(line):
            if in_block is not None:
                end = line.find("*/", k)
                if end < 0:
                    k = len(line)
                    break
                in_block, k = None, end + 2
                code.append(" ")
                continue
            if line.startswith("//", k):
                comment = line[k + 2:]
                break
            if line.startswith("/*", k):
                in_block, k = lineno, k + 2
                continue
            code.append(line[k])
            k += 1
        out.append((lineno, "".join(code), comment))
    if in_block is not None:
        raise ModelError(f"{source}: line {in_block}: a '/*' comment is never closed with '*/'")
    return out


class _Tokens:
    def __init__(self, text: str, source: str):
        self.source = source
        self.items: list[tuple[str, int]] = []
        self.directives: list[tuple[int, str]] = []
        self.pos = 0
        self.variables: dict[str, float] = {}
        self.warnings: list[str] = []
        for lineno, line, comment in _lines_and_comments(text, source):
            m = re.match(r"\s*spacegen:\s*(.*)$", comment) if comment is not None and not line.strip() else None
            if m:
                self.items.append((DIRECTIVE, lineno))
                self.items.append((m.group(1).strip(), lineno))
                continue
            self.items += [(t, lineno) for t in line.split()]

    def error(self, line: int, msg: str) -> ModelError:
        return ModelError(f"{self.source}: line {line}: {msg}")

    def more(self) -> bool:
        return self.pos < len(self.items)

    def next(self, what: str, directive: bool = False) -> tuple[str, int]:
        """The next token; a ``// spacegen:`` line is one only where ``directive`` allows it."""
        if not self.more():
            last = self.items[-1][1] if self.items else 1
            raise self.error(last, f"the file ends where {what} was expected")
        tok = self.items[self.pos]
        if tok[0] == DIRECTIVE and not directive:
            raise self.error(tok[1], f"{self.shown(self.pos)} comes where {what} was expected")
        self.pos += 1
        return tok

    def shown(self, at: int, line: int | None = None) -> str:
        """The token at index ``at`` as a message shows it, with its line when that is not ``line``."""
        if at >= len(self.items):
            return "the end of the file"
        tok, ln = self.items[at]
        if tok == DIRECTIVE and at + 1 < len(self.items):
            text = f"the '// spacegen: {self.items[at + 1][0]}' line"
        else:
            text = short_repr(tok)
        return text + (f" (line {ln})" if line is not None and ln != line else "")

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        return self.evaluate(tok, line, what)

    def numbers(self, n: int, what: str) -> list[float]:
        """n numbers; where one is missing, the error names the line of the first, how many
        came and the token that did instead (a keyword of the next line, often)."""
        start = self.items[self.pos][1] if self.more() else None
        got: list[float] = []
        for _ in range(n):
            at = self.pos
            try:
                got.append(self.number(what))
            except ModelError:
                if not got:
                    raise
                raise self.error(start, f"{what}: expected {n} numbers, got {len(got)} and then"
                                        f" {self.shown(at, start)}") from None
        return got

    def evaluate(self, tok: str, line: int, what: str) -> float:
        expr = re.sub(r"\$(\w+)", lambda m: self._var(m.group(1), line), tok)
        if "^" in expr or "**" in expr:
            raise self.error(line, f"{what}: {short_repr(tok)}: powers are not bioMod arithmetic (biorbd reads"
                                   " + - * / and parentheses); write the value")
        if "_" in re.sub(r"[A-Za-z]\w*", "", expr):
            raise self.error(line, f"{what}: {short_repr(tok)} is not a number")
        too_long = (f"{what}: {short_repr(tok)}: the expression is too long (spacegen reads at most"
                    f" {MAX_OPERATORS} operators and parentheses in one number)")
        if sum(expr.count(c) for c in "+-*/()") > MAX_OPERATORS:
            raise self.error(line, too_long)
        try:
            value = _arith(ast.parse(expr, mode="eval").body)
        except (SyntaxError, ValueError, TypeError, ZeroDivisionError, OverflowError):
            raise self.error(line, f"{what}: {short_repr(tok)} is not a number") from None
        except (RecursionError, MemoryError):
            raise self.error(line, too_long) from None
        if not math.isfinite(value):
            raise self.error(line, f"{what}: {short_repr(tok)} is not finite")
        return value

    def _var(self, name: str, line: int) -> str:
        if name not in self.variables:
            raise self.error(line, f"undefined variable ${name}")
        return repr(self.variables[name])


_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}


def _arith(node) -> float:
    """The value of an arithmetic expression: numbers, pi, + - * / and parentheses."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return float(node.value)
    if isinstance(node, ast.Name) and node.id.lower() == "pi":
        return math.pi
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
        v = _arith(node.operand)
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
        return float(_OPS[type(node.op)](_arith(node.left), _arith(node.right)))
    raise ValueError("not arithmetic")


def _rt(tk: _Tokens, in_matrix: bool, line: int, what: str) -> np.ndarray:
    if in_matrix:
        M = np.array(tk.numbers(16, f"{what} (16 numbers)"), float).reshape(4, 4)
        R = M[:3, :3]
        if not (np.allclose(M[3], [0, 0, 0, 1], atol=1e-9) and np.allclose(R.T @ R, np.eye(3), atol=1e-6)
                and np.linalg.det(R) > 0):
            raise tk.error(line, f"{what}: not a rotation and translation matrix: {M.tolist()}")
        Rn = project_rotation(R)
        dev = float(np.max(np.abs(Rn - R)))
        if dev > 1e-12:
            tk.warnings.append(f"{tk.source}: line {line}: {what}: the rotation is orthonormal only to"
                               f" {dev:.2g} (rounded digits): replaced by the nearest rotation matrix")
        M = M.copy()
        M[:3, :3] = Rn
        return M
    angles = tk.numbers(3, f"{what} angles")
    at = tk.pos
    seq, sline = tk.next(f"{what} angle sequence", directive=True)
    seq = seq.lower()
    if len(seq) != 3 or any(c not in LETTERS for c in seq):
        raise tk.error(sline, f"{what}: the angle sequence must be three of x, y, z (like xyz), got {tk.shown(at)}")
    t = tk.numbers(3, f"{what} translation")
    return A.pose(euler_matrix(seq, angles), t)


def parse_biomod(text: str, source: str = "<string>") -> BioMod:
    """Parse bioMod text; raises ModelError for what is not valid."""
    tk = _Tokens(text, source)
    version = gravity = name = None
    segments: list[Segment] = []
    skipped_blocks: dict[str, list[str]] = {}
    warnings: list[str] = []
    while tk.more():
        tok, line = tk.next("a keyword", directive=True)
        key = tok.lower()
        if tok == DIRECTIVE:
            words = tk.next("a directive")[0].split()
            if len(words) == 2 and words[0] == "model":
                name = words[1]
            continue
        if key == "version":
            v = tk.number("the version")
            if v not in (1, 2, 3, 4):
                raise tk.error(line, f"version {v:g}: biorbd reads bioMod versions 1 to 4")
            version = int(v)
        elif key == "gravity":
            gravity = tuple(tk.numbers(3, "gravity"))
        elif key in HEADER_FLAGS:
            v = tk.number(key)
            if v not in (0, 1):
                raise tk.error(line, f"{tok} must be 0 or 1, got {v:g}")
            warnings.append(f"{source}: line {line}: ignored '{tok} {v:g}': not part of a spacegen model"
                            + (" (the trunk is free-floating, never actuated)" if key == "root_actuated"
                               else " (spacegen has no external forces)"))
        elif key == "variables":
            while True:
                at = tk.pos
                t, ln = tk.next("endvariables", directive=True)
                if t.lower() == "endvariables":
                    break
                if not t.startswith("$"):
                    raise tk.error(ln, f"variables: expected a $name or 'endvariables', got {tk.shown(at)}")
                if t[1:] in tk.variables:
                    raise tk.error(ln, f"variable {t} is defined twice")
                tk.variables[t[1:]] = tk.number(f"variable {t}")
        elif key == "segment":
            sname, _ = tk.next("a segment name")
            if any(s.name == sname for s in segments):
                raise tk.error(line, f"segment '{sname}' is defined twice")
            segments.append(_segment(tk, sname, line, in_matrix_default=version is not None and version < 3))
        else:
            # a block we do not read: skip to its end keyword, and say so
            if key in UNNAMED_BLOCKS:
                bname = f"line {line}"
            else:
                bname, _ = tk.next(f"the name of the {tok}") if tk.more() else ("", line)
            end = "end" + key
            start = tk.pos
            while tk.more() and tk.items[tk.pos][0].lower() not in (end, "segment", key):
                tk.pos += 1
            if tk.more() and tk.items[tk.pos][0].lower() != end:
                t, ln = tk.items[tk.pos]
                raise tk.error(line, f"{tok} {bname!r}: no '{end}' before the {t!r} on line {ln}")
            if not tk.more():
                tk.pos = start
                raise tk.error(line, f"unknown keyword {tok!r} (not a bioMod keyword that spacegen knows,"
                                     f" and no '{end}' follows it)")
            tk.pos += 1
            skipped_blocks.setdefault(key, []).append(bname)
    if version is None:
        warnings.append(f"{source}: no 'version' line; read as version 4")
    for key, names in skipped_blocks.items():
        shown = ", ".join(names[:6]) + (f" and {len(names) - 6} more" if len(names) > 6 else "")
        warnings.append(f"{source}: ignored {len(names)} {key} block(s) ({shown}): not part of a spacegen model")
    what: dict[str, list[str]] = {}
    for s in segments:
        for w in sorted(s.skipped):
            what.setdefault(w, []).append(s.name)
    for w, names in what.items():
        warnings.append(f"{source}: ignored the {w} of {len(names)} segment(s) ({', '.join(names[:6])}"
                        f"{' ...' if len(names) > 6 else ''}): not part of a spacegen model")
    return BioMod(version, gravity, segments, name, tk.warnings + warnings)


def _segment(tk: _Tokens, name: str, line: int, in_matrix_default: bool) -> Segment:
    seg = Segment(name, line)
    in_matrix = in_matrix_default
    rt_line = inertia_line = None
    given: dict[str, int] = {}
    label = f"segment '{name}'"
    while True:
        tok, ln = tk.next(f"'endsegment' of {label}", directive=True)
        key = tok.lower()
        if tok == DIRECTIVE:
            words = tk.next("a directive")[0].split()
            if words and words[0] == "joints":
                seg.joint_names = words[1:]
            continue
        if key == "endsegment":
            break
        if key == "parent":
            seg.parent = tk.next(f"the parent of {label}")[0]
        elif key == "rtinmatrix":
            if rt_line is not None:
                raise tk.error(ln, f"{label}: RTinMatrix after the RT of line {rt_line} (biorbd needs it"
                                   " before)")
            v = tk.number(f"{label}: RTinMatrix")
            if v not in (0, 1):
                raise tk.error(ln, f"{label}: RTinMatrix must be 0 or 1, got {v:g}")
            in_matrix = bool(v)
        elif key == "rt":
            seg.rt = _rt(tk, in_matrix, ln, f"{label}: RT")
            rt_line = ln
        elif key in ("translations", "rotations"):
            at = tk.pos
            seq = tk.next(f"{label}: {key}", directive=True)[0].lower()
            if not seq or any(c not in LETTERS for c in seq):
                raise tk.error(ln, f"{label}: {key} must be letters among x, y, z (like xyz), got"
                                   f" {tk.shown(at, ln)}"
                                   + (" (quaternion rotations are not supported)" if seq == "q" else ""))
            setattr(seg, key, seq)
        elif key in ("mass", "com", "centerofmass"):
            what = "mass" if key == "mass" else "com"
            if what in given:
                tk.warnings.append(f"{tk.source}: line {ln}: {label}: a second {tok} (the first is on line"
                                   f" {given[what]}): the last one is used, as biorbd does")
            given[what] = ln
            if what == "mass":
                seg.mass = tk.number(f"{label}: mass")
            else:
                seg.com = np.array(tk.numbers(3, f"{label}: com"))
        elif key in ("inertia", "inertiamatrix", "inertia_xxyyzz") and inertia_line is not None:
            raise tk.error(ln, f"{label}: a second inertia ({tok}; the first is on line {inertia_line})")
        elif key in ("inertia", "inertiamatrix"):
            inertia_line = ln
            seg.inertia = np.array(tk.numbers(9, f"{label}: inertia (9 numbers)")).reshape(3, 3)
            if not np.allclose(seg.inertia, seg.inertia.T, rtol=1e-9, atol=1e-12):
                raise tk.error(ln, f"{label}: the inertia matrix is not symmetric: {seg.inertia.tolist()}")
        elif key == "inertia_xxyyzz":
            inertia_line = ln
            seg.inertia = np.diag(tk.numbers(3, f"{label}: inertia_xxyyzz"))
        elif key in SKIPPED_SEGMENT_KEYS:
            n = SKIPPED_SEGMENT_KEYS[key]
            if n is None:
                tk.next(f"{label}: {key}")
            elif n == "dofs":
                tk.numbers(2 * seg.ndof, f"{label}: {key} (two numbers per degree of freedom)")
            elif n == "dof":
                tk.numbers(seg.ndof, f"{label}: {key} (one number per degree of freedom)")
            elif n == "rt":
                _rt(tk, False, ln, f"{label}: {key}")
            else:
                for _ in range(n):
                    tk.next(f"{label}: {key}")
            seg.skipped.add(SKIPPED_SEGMENT_WHAT[key])
        else:
            raise tk.error(ln, f"{label}: unknown keyword {tok!r} in a segment")
    if seg.joint_names is not None and len(seg.joint_names) != seg.ndof:
        raise tk.error(line, f"{label}: the '// spacegen: joints' line names {len(seg.joint_names)} joints,"
                             f" but the segment has {seg.ndof} degrees of freedom")
    return seg


# ----------------------------------------------------------------------------- import

def import_biomod(path: str | Path, name: str | None = None, free_root: bool = False) -> ImportResult:
    """Read a bioMod file into a model; raises ModelError listing every problem.

    ``free_root``: accept a root segment with fewer than six degrees of freedom
    (a planar model, say), and make it free-floating anyway.
    """
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ModelError(f"{source}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ModelError(f"{source}: cannot read: {e}") from None
    bm = parse_biomod(text, source)
    return model_from_biomod(bm, source, name or bm.name or path.stem, free_root=free_root)


def _dof_names(segment: str, kind: str, axes: str) -> list[str]:
    """``<segment>_RotX`` and so on; an axis named again gets its count (``_RotZ2``)."""
    return [f"{segment}_{kind}{c.upper()}" + (str(axes[:k + 1].count(c)) if axes[:k].count(c) else "")
            for k, c in enumerate(axes)]


def _split_root(root: Segment, segments: list[Segment], parent: dict, source: str):
    """``(trunk, segments above it)`` when the root's free joint is written over a chain of
    segments (``pelvis_translation`` with translations xyz, then ``pelvis_rotation_transform``
    with rotations xyz, as the OpenSim converters write it), else None.

    The segments above the trunk must be massless, with one child each, and the chain must
    give three translations and three rotations, each about three different axes, the
    translations in segments above the rotations or below them. Whatever fixed RT lies between
    them, the trunk's pose is then free: spacegen's trunk pose M01 replaces them all.
    """
    if root.ndof == 0 or root.ndof == 6:
        return None
    children: dict[str, list[Segment]] = {}
    for s in segments:
        if parent.get(s.name) is not None:
            children.setdefault(parent[s.name], []).append(s)
    chain_, s = [], root
    while True:
        kids = children.get(s.name, [])
        trans = "".join(c.translations for c in chain_ + [s])
        rots = "".join(c.rotations for c in chain_ + [s])
        if sorted(trans) == ["x", "y", "z"] and sorted(rots) == ["x", "y", "z"]:
            break
        if s.mass != 0.0 or len(kids) != 1 or len(trans) > 3 or len(rots) > 3:
            return None
        chain_.append(s)
        s = kids[0]
    # translations all above or all below the rotations: kinds in at most two runs
    kinds = "".join("t" * len(c.translations) + "r" * len(c.rotations) for c in chain_ + [s])
    if kinds not in ("tttrrr", "rrrttt"):
        return None
    return s, chain_


def model_from_biomod(bm: BioMod, source: str, name: str, free_root: bool = False) -> ImportResult:
    warnings = list(bm.warnings)
    problems: list[str] = []
    names = {s.name for s in bm.segments}
    segs = {s.name: s for s in bm.segments}

    def ground(s: Segment) -> bool:
        return s.parent is None or (s.parent.lower() in GROUND_NAMES and s.parent not in names)

    for s in bm.segments:
        if s.parent == s.name:
            problems.append(f"{source}: segment '{s.name}' (line {s.line}) is its own parent")
        elif not ground(s) and s.parent not in names:
            problems.append(f"{source}: segment '{s.name}' (line {s.line}): unknown parent '{s.parent}' (no"
                            " segment before it has that name; only 'root' and 'base' mean the ground)")
        elif not ground(s) and bm.segments.index(segs[s.parent]) > bm.segments.index(s):
            problems.append(f"{source}: segment '{s.name}' (line {s.line}): its parent '{s.parent}' is"
                            " defined after it")
    if problems:
        raise ModelError(problems)
    parent = {s.name: (None if ground(s) else s.parent) for s in bm.segments}
    # Segments fixed to the ground without mass are offsets of the free trunk: drop them.
    dropped = []
    for s in bm.segments:
        if parent[s.name] is None and s.ndof == 0 and s.mass == 0.0:
            dropped.append(s.name)
            for c in bm.segments:
                if parent[c.name] == s.name:
                    parent[c.name] = None
    if dropped:
        warnings.append(f"{source}: massless segment(s) fixed to the ground dropped: {', '.join(dropped)}"
                        " (spacegen's trunk flies freely, so their RT does not matter)")
    roots = [s for s in bm.segments if parent[s.name] is None and s.name not in dropped]
    if len(roots) != 1:
        raise ModelError(f"{source}: " + ("no segment with mass" if not roots else
                         f"{len(roots)} segments hang from the ground ({', '.join(s.name for s in roots)}):"
                         " spacegen needs one tree under one free-floating root segment"))
    root = roots[0]
    split = _split_root(root, bm.segments, parent, source)
    if split is not None:
        # the free joint is written over two segments (OpenSim models converted to bioMod): the
        # lower one is the trunk, and the ones above it, without mass, are dropped
        top, chain_ = split
        for s in chain_:
            dropped.append(s.name)
        parent[root.name] = None
        parent[top.name] = None
        warnings.append(f"{source}: the root's six degrees of freedom are written over segments"
                        f" {', '.join(repr(s.name) for s in chain_ + [top])} (translations"
                        f" {''.join(s.translations for s in chain_ + [top])}, rotations"
                        f" {''.join(s.rotations for s in chain_ + [top])}): segment '{top.name}' is the"
                        " free-floating trunk, and the massless segments above it are dropped")
        root = top
    if split is None and (sorted(root.translations) != ["x", "y", "z"] or sorted(root.rotations) != ["x", "y", "z"]):
        what = (f"translations {root.translations or '(none)'} and rotations {root.rotations or '(none)'}")
        if not free_root:
            raise ModelError(f"{source}: segment '{root.name}' (line {root.line}), the root, has {what}:"
                             " spacegen's trunk flies freely in 3D, so the root segment needs translations"
                             " x, y, z and rotations about x, y and z (import with --free-root to make it"
                             " free-floating anyway)")
        warnings.append(f"{source}: segment '{root.name}', the root, has {what}: made free-floating"
                        " (--free-root), with six degrees of freedom")
    elif split is None and (root.translations != "xyz" or root.rotations != "xyz"):
        warnings.append(f"{source}: segment '{root.name}', the root, has translations {root.translations} and"
                        f" rotations {root.rotations}: spacegen's trunk pose replaces them")
    if split is None and not np.allclose(root.rt, np.eye(4), rtol=0.0, atol=1e-15):
        warnings.append(f"{source}: segment '{root.name}', the root, has an RT: spacegen's trunk pose M01"
                        " replaces it (the trunk frame is the segment's own frame, while biorbd's root"
                        " coordinates start from that RT)")
    order = [root] + [s for s in bm.segments if s is not root and s.name not in dropped]
    nodes = []
    for s in order:
        label = f"segment '{s.name}' (line {s.line})"
        if s.mass < 0.0:
            problems.append(f"{source}: {label}: negative mass {s.mass!r}")
            continue
        joints = []
        if s is not root:
            names_ = s.joint_names or (_dof_names(s.name, "Trans", s.translations)
                                       + _dof_names(s.name, "Rot", s.rotations))
            kinds = ["prismatic"] * len(s.translations) + ["revolute"] * len(s.rotations)
            joints = [JointSpec(n, k, np.array(LETTERS[c])) for n, k, c in
                      zip(names_, kinds, s.translations + s.rotations)]
        nodes.append(Node(s.name, parent[s.name], np.eye(4) if s is root else s.rt, joints, float(s.mass),
                          s.com.copy(), s.inertia.copy(), label))
    if problems:
        raise ModelError(problems)
    nodes = fold_massless(nodes, source, warnings)
    header = [f"Imported by spacegen from the bioMod {Path(source).name}.",
              f"Segment '{root.name}' is the free-floating trunk."]
    return build(nodes, name, source, warnings, gravity=bm.gravity or DEFAULT_GRAVITY, header=header)


# ----------------------------------------------------------------------------- export

def _principal(u: np.ndarray) -> str | None:
    for c, v in LETTERS.items():
        if np.array_equal(u, np.array(v)):
            return c
    return None


def _frame_for(u: np.ndarray) -> np.ndarray:
    """A rotation C with C e_x = u."""
    u = u / np.linalg.norm(u)
    helper = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    v = np.cross(helper, u)
    v /= np.linalg.norm(v)
    w = np.cross(u, v)
    return np.column_stack([u, v, w])


def _groups(body, value) -> list[tuple[np.ndarray | None, str, str, list[str]]]:
    """The joint axes of a body as segments: (C or None, translations, rotations, names)."""
    groups: list = []
    cur = None
    for joint in body.joints:
        u = np.asarray(chain.joint_axis(joint, value), float)
        c = _principal(u)
        prism = joint.type == "prismatic"
        if c is None:
            groups.append([_frame_for(u), "x" if prism else "", "" if prism else "x", [joint.name]])
            cur = None
            continue
        if cur is None or (prism and cur[2]) or c in (cur[1] if prism else cur[2]):
            cur = [None, "", "", []]
            groups.append(cur)
        if prism:
            cur[1] += c
        else:
            cur[2] += c
        cur[3].append(joint.name)
    return [tuple(g) for g in groups]


def _matrix_rt(M: np.ndarray) -> list[str]:
    rows = ["    RTinMatrix 1", "    RT"]
    rows += ["        " + " ".join(number_text(x) for x in M[r]) for r in range(4)]
    return rows


def export_biomod(model: Model, root_rotations: str = "xyz") -> tuple[str, list[str]]:
    """bioMod text of the model (parameters at their default values) and the warnings.

    biorbd's generalized coordinates of the file are the trunk's six (see
    :func:`generator.interop.biorbd.root_state`, with ``seq = root_rotations``) followed by the model's
    coordinates in model order.  The root's Euler angles are singular where the
    middle one is +-pi/2: choose ``root_rotations`` so that the motion stays away
    from it (a somersault about y: ``yxz``, somersault, tilt, twist).
    """
    seq = check_sequence(root_rotations)
    R_doc = " ".join(f"R{c}({a})" for c, a in zip(seq, "abc"))
    value = model.resolver(None)
    warnings: list[str] = []
    out = ["version 4", "", f"// spacegen: model {model.name}",
           f"// Exported by spacegen from model '{model.name}' ({comment_text(Path(model.source).name)}).",
           "// The first segment is the free-floating trunk: translations x, y, z of its origin in the",
           f"// inertial frame, then the rotations R = {R_doc}. The '// spacegen: joints' lines",
           "// name the joint coordinates for spacegen's importer (biorbd reads them as comments)."]
    if model.parameters:
        out.append("// Parameters at their default values: "
                   + ", ".join(f"{n} = {v!r}" for n, v in model.parameters))
    out += ["", "gravity " + " ".join(number_text(value(g)) for g in model.gravity), ""]
    fresh = fresh_names(b.name for b in model.bodies)

    # biorbd reads 'parent root' as the ground: a body named root (any case) gets another name
    seg_of = {}
    for body in model.bodies:
        seg_of[body.name] = body.name
        if body.name.lower() == "root":
            seg_of[body.name] = fresh(f"{body.name}_segment")
            warnings.append(f"{model.source}: body '{body.name}' is written as segment '{seg_of[body.name]}': biorbd reads"
                            f" 'parent {body.name}' as the ground")

    def inertial(body) -> list[str]:
        I = np.asarray(A.inertia_tensor([value(v) for v in body.inertia]), float)
        rows = [f"    mass {number_text(value(body.mass))}",
                "    com " + " ".join(number_text(value(v)) for v in body.com), "    inertia"]
        return rows + ["        " + " ".join(number_text(x) for x in I[r]) for r in range(3)]

    def dofs(trans: str, rot: str, names: list[str]) -> list[str]:
        rows = []
        if trans:
            rows.append(f"    translations {trans}")
        if rot:
            rows.append(f"    rotations {rot}")
        if names:
            rows.append("    // spacegen: joints " + " ".join(names))
        return rows

    for i, body in enumerate(model.bodies):
        if i == 0:
            out += [f"segment {seg_of[body.name]}", "    translations xyz", f"    rotations {seq}"]
            out += inertial(body) + ["endsegment", ""]
            continue
        P = np.asarray(chain.placement(body, value), float)
        rpy = [float(value(v)) for v in body.rpy]
        xyz = [float(value(v)) for v in body.xyz]
        euler_rt = ["    RTinMatrix 0",
                    f"    RT {number_text(rpy[2])} {number_text(rpy[1])} {number_text(rpy[0])} zyx {' '.join(number_text(x) for x in xyz)}"]
        groups = _groups(body, value)
        parent = seg_of[body.parent]
        before = None  # rotation to undo at the start of the next segment (None: RT is P)
        last_own = groups and groups[-1][0] is None
        for k, (C, trans, rot, names) in enumerate(groups):
            if k == len(groups) - 1 and last_own:
                break
            seg = fresh(f"{body.name}_{names[0]}")
            if before is None:
                M = P if C is None else P @ A.pose(C, np.zeros(3))
            else:
                M = A.pose(before.T @ (np.eye(3) if C is None else C), np.zeros(3))
            rt = euler_rt if (before is None and C is None) else _matrix_rt(np.asarray(M, float))
            out += [f"segment {seg}", "    // virtual segment of spacegen: a joint axis of body"
                    f" '{body.name}'", f"    parent {parent}"] + rt + dofs(trans, rot, names)
            out += ["    mass 0", "endsegment", ""]  # biorbd gives a segment without mass 1e-8 kg
            parent = seg
            before = np.eye(3) if C is None else C
        out += [f"segment {seg_of[body.name]}", f"    parent {parent}"]
        if before is None:
            out += euler_rt
        elif np.array_equal(before, np.eye(3)):
            pass
        else:
            out += _matrix_rt(A.pose(before.T, np.zeros(3)))
        if last_own:
            _, trans, rot, names = groups[-1]
            out += dofs(trans, rot, names)
        out += inertial(body) + ["endsegment", ""]
    return "\n".join(out), warnings
