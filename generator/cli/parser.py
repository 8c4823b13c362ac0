"""What every subcommand shares: the one-line argument errors, number and path arguments,
the console and its tables, and the model argument."""

from __future__ import annotations

import argparse
import re
import sys

import numpy as np

from generator.model import BUNDLED_MODELS, DEFAULT_MODEL
from generator.tables import parse_integer, parse_number

EXIT_BAD_INPUT = 2
MODEL_HELP = f"a model file, or a bundled model ({', '.join(BUNDLED_MODELS)}); default {DEFAULT_MODEL}"


NEGATIVE_VALUE = re.compile(r"^-(?:\.?[0-9]|inf|nan)", re.ASCII | re.IGNORECASE)
"""A word that argparse is to take as a value, not as an option: a negative number or a
list starting with one.  argparse's own pattern knows only ``-2`` and ``-.2``, so
``--origin 0 -1e-3 0`` and ``--twist -1,0,0,0,0,0`` were "expected 3 arguments" / "expected
one argument".  No option of spacegen's starts with a digit, ``inf`` or ``nan``."""


class OneLineParser(argparse.ArgumentParser):
    """argparse with the project's error format: one ``spacegen: error:`` line (with the
    command and a pointer to its help), exit status 2, instead of the usage block.

    ``own_prefix``: the line starts with the parser's own name instead, as every message of
    ``spacegen analyze`` does (``spacegen analyze: error: ...``)."""

    def __init__(self, *args, own_prefix: bool = False, **kwargs):
        super().__init__(*args, **kwargs)
        self.own_prefix = own_prefix
        self._negative_number_matcher = NEGATIVE_VALUE

    def error(self, message: str):
        if self.own_prefix:
            start = f"{self.prog}: error: "
        else:
            command = self.prog.removeprefix("spacegen").strip()
            start = f"spacegen: error: {command}: " if command else "spacegen: error: "
        self.exit(EXIT_BAD_INPUT, f"{start}{message} (see {self.prog} -h)\n")

    def parse_args(self, args=None, namespace=None):
        """As argparse's, but an unknown argument is reported by the subcommand it was given to."""
        parsed, extra = self.parse_known_args(args, namespace)
        if extra:
            self._parser_of(parsed).error(f"unrecognized arguments: {' '.join(extra)}")
        return parsed

    def _parser_of(self, parsed) -> argparse.ArgumentParser:
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                chosen = action.choices.get(getattr(parsed, action.dest, None) or "")
                if chosen is not None:
                    return chosen._parser_of(parsed) if isinstance(chosen, OneLineParser) else chosen
        return self


def text_table(rows: list[list[str]]) -> list[str]:
    """``rows`` as lines of columns, the first left-aligned in at least 15 characters, the
    others right-aligned in at least 11, each wide enough for its longest entry and one
    space apart."""
    widths = [max(15 if k == 0 else 11, *(len(r[k]) for r in rows)) for k in range(len(rows[0]))]
    return [" ".join([r[0].ljust(widths[0]), *(t.rjust(w) for t, w in zip(r[1:], widths[1:]))]) for r in rows]


def path_arg(text: str) -> str:
    """A file or folder path, for argparse's ``type=``; an empty one is refused (the
    operating system would read it as the current folder, or as no file at all)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path")
    return text


def float_arg(text: str) -> float:
    """A finite number (:func:`~generator.tables.parse_number`), for argparse's ``type=``."""
    try:
        v = parse_number(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not np.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite")
    return v


def int_arg(text: str) -> int:
    """A whole number (:func:`~generator.tables.parse_integer`), for argparse's ``type=``."""
    try:
        return parse_integer(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None


def console():
    """The console of a command's report on stdout.  What it prints holds paths as given,
    so no rich markup (``[red]``, a ``[/x]`` that raised MarkupError) and no ``:emoji:`` codes."""
    from rich.console import Console
    return Console(stderr=False, highlight=False, soft_wrap=True, markup=False, emoji=False)


def warn(line: str) -> None:
    print(f"spacegen: warning: {line}", file=sys.stderr)


def warn_unused(model) -> None:
    unused = model.unused_parameters()
    if unused:
        warn(f"{model.source}: parameter(s) {', '.join(unused)} are not used by any"
             " field (they are still inputs of the generated functions)")
