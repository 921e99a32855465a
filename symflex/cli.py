"""The ``symflex`` command line.

Subcommands live in :mod:`symflex.commands`; each module listed in
:data:`COMMANDS` has ``register(subparsers)``, which adds its parser and sets
``func(args) -> int``. Adding a command is one line in :data:`COMMANDS`.

Every user error (:class:`symflex.errors.SymflexError`) is printed as one line,
``symflex: <file>: <item>: <what> (fix: <how>)``, to stderr with exit status 2
and no traceback; argparse usage errors also exit with 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

import warnings

from symflex.errors import SymflexError, SymflexWarning

#: Modules providing subcommands, in the order ``symflex --help`` lists them.
COMMANDS: tuple[str, ...] = (
    "symflex.commands.bcs",
    "symflex.commands.modes",
    "symflex.commands.derive",
    "symflex.commands.simulate",
    "symflex.commands.generate",
    "symflex.commands.study",
)

EXIT_USER_ERROR = 2


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (like every other user error)."""

    def error(self, message: str):
        where = self.prog.removeprefix("symflex").strip()
        prefix = f"symflex: {where}: " if where else "symflex: "
        self.exit(EXIT_USER_ERROR, f"{prefix}{message} (fix: see '{self.prog} --help')\n")


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser with the registered subcommands.

    Command modules are named after their command (``symflex.commands.bcs``
    registers ``bcs``). When ``argv`` names a command, only its module is
    imported, so a quick command does not pay for the heavy imports of the
    others; otherwise (``--help``, a typo) all are, and argparse lists them.
    """
    parser = _Parser(prog="symflex", description="Symbolic-numeric equations of flexible "
                                     "multibody systems, with boundary conditions chosen from the topology.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    word = next((a for a in (argv or []) if not a.startswith("-")), None)
    chosen = [m for m in COMMANDS if m.rsplit(".", 1)[-1] == word] or COMMANDS
    for name in chosen:
        importlib.import_module(name).register(sub)
    return parser


def error_line(err: SymflexError) -> str:
    """The one line printed for a user error (inner line breaks folded)."""
    return "symflex: " + " ".join(str(err).split())


def _show_warning(message, category, filename, lineno, file=None, line=None, _default=warnings.showwarning):
    """symflex's own warnings as one line, ``symflex: warning: <text>``; others as Python prints them."""
    if issubclass(category, SymflexWarning):
        print("symflex: warning: " + " ".join(str(message).split()), file=file or sys.stderr)
    else:
        _default(message, category, filename, lineno, file, line)


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = build_parser(argv).parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2); argparse already printed
        return exc.code if isinstance(exc.code, int) else EXIT_USER_ERROR
    warnings.showwarning = _show_warning
    try:
        return int(args.func(args) or 0)
    except SymflexError as err:
        print(error_line(err), file=sys.stderr)
        return EXIT_USER_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
