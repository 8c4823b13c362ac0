"""Names from other formats made into the C identifiers that a model needs."""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Callable, Iterable

from generator.model.format import C_KEYWORDS, MAX_NAME

_BAD = re.compile(r"[^A-Za-z0-9_]")


def c_identifier(name: str, prefix: str) -> str:
    """``name`` made into a valid model name: every other character becomes
    '_', a leading digit (or an empty name) gets ``prefix``, and C keywords and
    reserved names (a leading '__', or '_' and a capital) are changed.

    The result may still be longer than the model allows; the caller reports it.
    """
    s = _BAD.sub("_", name)
    if not s or s[0].isdigit():
        s = f"{prefix}_{s}"
    if s.startswith("__") or (s.startswith("_") and len(s) > 1 and s[1].isupper()):
        s = prefix + s
    if s in C_KEYWORDS:
        s = s + "_"
    return s


def model_identifier(name: str) -> str:
    """``name`` made into a valid model name: :func:`c_identifier`, then runs of '_'
    made one and '_' stripped from both ends (a model name starts with a letter and
    has no '__' and no trailing '_'); ``model_`` before anything else that leads, and
    ``_model`` after a C keyword."""
    s = re.sub("_+", "_", c_identifier(name, "model")).strip("_")
    if not s or not s[0].isalpha():
        s = f"model_{s}".rstrip("_")
    if s in C_KEYWORDS:
        s = f"{s}_model"
    return s


def fresh_names(taken: Iterable[str]) -> Callable[[str], str]:
    """A function that gives ``base``, or the first of ``base_2``, ``base_3`` ... that is not
    taken yet (by ``taken`` or an earlier call), and takes it."""
    used = set(taken)

    def fresh(base: str) -> str:
        name, k = base, 2
        while name in used:
            name, k = f"{base}_{k}", k + 1
        used.add(name)
        return name
    return fresh


class NameTable:
    """Sanitises the names of one kind (bodies, or joints) and checks them.

    ``add(original)`` returns the new name; ``problems`` lists the names that
    are too long or that two originals share (also when they differ only in
    case: the generated C macros are upper case); ``renamed`` lists the changes.
    """

    def __init__(self, kind: str, prefix: str, source: str, reserved: dict[str, str] | None = None):
        self.kind = kind
        self.prefix = prefix
        self.source = source
        self.folded: dict[str, str] = {} if reserved is None else {k.upper(): v for k, v in reserved.items()}
        self.problems: list[str] = []
        self.renamed: list[tuple[str, str]] = []

    def add(self, original: str) -> str:
        new = c_identifier(original, self.prefix)
        if new != original:
            self.renamed.append((original, new))
        if len(new) > MAX_NAME:
            self.problems.append(f"{self.source}: {self.kind} '{original}': the name is longer than"
                                 f" {MAX_NAME} characters (spacegen's names become C identifiers);"
                                 " shorten it in the source file")
        key = new.upper()
        if key in self.folded:
            other = self.folded[key]
            self.problems.append(f"{self.source}: {self.kind} '{original}': its C name '{new}' clashes"
                                 f" with that of '{other}' (names become C identifiers, compared"
                                 " without case); rename one of them in the source file")
        else:
            self.folded[key] = original
        return new

    def warnings(self) -> list[str]:
        if not self.renamed:
            return []
        shown = ", ".join(f"'{a}' -> '{b}'" for a, b in self.renamed[:8])
        more = f" and {len(self.renamed) - 8} more" if len(self.renamed) > 8 else ""
        return [f"{self.source}: {len(self.renamed)} {self.kind} name(s) changed into C identifiers:"
                f" {shown}{more}"]


def short_repr(value, limit: int = 40) -> str:
    """``repr(value)`` for a message, cut to its first 30 characters (and its length) when it
    is longer than ``limit``; a string is cut before it is quoted."""
    text = repr(value)
    if len(text) <= limit:
        return text
    if isinstance(value, str):
        return repr(value[:30]) + f"... ({len(value)} characters)"
    return text[:30] + f"... ({len(text)} characters)"


def comment_text(text: str, xml: bool = False) -> str:
    """``text`` (a file path, say) safe inside a one-line comment: control characters and
    line separators escaped as Python writes them; for an XML comment, no ``--``."""
    out = "".join(ch.encode("unicode_escape").decode("ascii")
                  if unicodedata.category(ch) in ("Cc", "Zl", "Zp") else ch
                  for ch in text)
    if xml:
        while "--" in out:
            out = out.replace("--", "- -")
        if out.endswith("-"):
            out += " "
    return out
