"""The ``symflex`` command line.

Subcommands live in :mod:`symflex.commands`; each module listed in
:data:`COMMANDS` has ``register(subparsers)``, which adds its parser and sets
``func(args) -> int``. Adding a command is one line in :data:`COMMANDS`.

Every user error (:class:`symflex.errors.SymflexError`) is printed as one line,
``symflex: <file>: <item>: <what> (fix: <how>)``, to stderr with exit status 2
and no traceback; argparse usage errors also exit with 2. Warnings are one
line too, ``symflex: warning: <what>``. When the reader of the output goes
away (``symflex ... | head``), the command stops quietly with status 141, as a
program ended by ``SIGPIPE`` does.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings

from symflex.errors import SymflexError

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
#: Exit status when stdout is a pipe closed by its reader: 128 + SIGPIPE, what the shell reports
#: for a program the signal ends (so ``set -o pipefail`` sees the same as for ``cat``).
EXIT_BROKEN_PIPE = 141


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


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` for the command line: ``symflex: warning: <message>``, one line."""
    print("symflex: warning: " + " ".join(str(message).split()), file=sys.stderr if file is None else file)


def _discard_stdout() -> None:
    """Point stdout at the null device, so the interpreter's final flush into the closed pipe is silent."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout is not a file descriptor (captured, replaced)
        pass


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
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            status = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not at the interpreter's exit
        return status
    except SymflexError as err:
        print(error_line(err), file=sys.stderr)
        return EXIT_USER_ERROR
    except BrokenPipeError:
        _discard_stdout()
        return EXIT_BROKEN_PIPE
    except OSError as exc:  # the environment, not the input: a full disk, a file that cannot be written
        where = exc.filename if exc.filename is not None else "output"
        print(f"symflex: {where}: {exc.strerror or exc} (fix: check the path, its permissions and the free space)",
              file=sys.stderr)
        return EXIT_USER_ERROR


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
