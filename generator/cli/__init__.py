"""The ``spacegen`` command line: generate C and CasADi for a rigid-body chain, and use it.

The commands: check, generate, lock, simulate, verify, analyze, import, export, sweep, animate.

One module per subcommand, each with ``register(subparsers)`` and ``run(args)``;
:mod:`~generator.cli.parser` holds what they share.  Only the module of the command
given is imported (``spacegen generate`` does not pay for the analysis, studies or
interop imports); ``spacegen -h`` and a command line without a known command import all.  Bad input is reported as
``spacegen: error: ...`` lines on stderr with exit status 2; no Python traceback
reaches the user for it.  A command may set its own prefix (``prefix`` among its parser's
defaults): ``spacegen analyze: error: ...``.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys

from generator import __version__
from generator.cli.parser import EXIT_BAD_INPUT, OneLineParser
from generator.errors import SpacegenError


COMMANDS = {
    "check": "check", "generate": "generate", "lock": "lock", "simulate": "simulate", "verify": "verify",
    "analyze": "analyze", "import": "interop", "export": "interop", "sweep": "studies", "animate": "studies",
}
"""Each command and the module of :mod:`generator.cli` that registers it, in help order."""

DESCRIPTION = "The spacegen command line: generate C and CasADi for a rigid-body chain, and use it."
"""The description of ``spacegen -h``: plain text (the module's docstring is RST)."""


def _module(name: str):
    return importlib.import_module(f"generator.cli.{name}")


def build_parser(command: str | None = None) -> OneLineParser:
    """The parser of every command, or of ``command`` alone."""
    ap = OneLineParser(prog="spacegen", description=DESCRIPTION)
    ap.add_argument("--version", action="version", version=f"spacegen {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    done = set()
    for cmd, module in COMMANDS.items():
        if module in done or (command is not None and cmd != command):
            continue
        done.add(module)
        _module(module).register(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    # a path that is not UTF-8 (surrogate escapes) is printed as its bytes, as ls prints it,
    # not a UnicodeEncodeError after the outputs are written (stdout is strict in a UTF-8 locale)
    errors = getattr(sys.stdout, "errors", None)
    escaping = errors == "strict" and hasattr(sys.stdout, "reconfigure")
    if escaping:
        sys.stdout.reconfigure(errors="surrogateescape")
    try:
        return _main(sys.argv[1:] if argv is None else list(argv))
    except KeyboardInterrupt:   # also while the command's modules are imported
        print("spacegen: interrupted", file=sys.stderr)
        return 130
    finally:
        if escaping:
            with contextlib.suppress(Exception):
                sys.stdout.reconfigure(errors=errors)


def _main(argv: list[str]) -> int:
    command = argv[0] if argv and argv[0] in COMMANDS else None
    args = build_parser(command).parse_args(argv)
    prefix = getattr(args, "prefix", "spacegen")
    try:
        return args.func(args)
    except SpacegenError as e:
        for line in e.problems:
            print(f"{prefix}: error: {line}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:   # stdout closed early (spacegen ... | head): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1   # as rich does for its own output
    except OSError as e:   # an output path that cannot be created or written
        where = e.filename if e.filename is not None else "output"
        print(f"{prefix}: error: {where}: {e.strerror or e}", file=sys.stderr)
        return EXIT_BAD_INPUT
