"""``symflex modes``: mode shapes of one beam for a boundary-condition pair.

``symflex modes --bc pinned-free -n 5 [--length L --EI .. --rhoA .. --EA ..
--GJ .. --rhoIp ..] [--fem ELEMENTS] [--kind bending|axial|torsion] [--json]``

:mod:`symflex.commands.modes` registers :func:`add_modes_parser` (also
available as ``register``); :func:`modes_for_bc` is the single entry point
that a model-file form (modes of every body with the rule's conditions) reuses.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from symflex.errors import ModeError, SymflexError
from symflex.flex.enums import parse_bc_pair, parse_kind
from symflex.flex.modes import ModeSet, modes_for_bc
from symflex.flex.section import Section

EXIT_USER_ERROR = 2


def add_modes_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``modes`` subcommand to an ``argparse`` subparsers object."""
    p = subparsers.add_parser("modes", help="mode shapes and frequencies of a beam",
                              description="Eigenfrequencies, rigid modes and reference frame of a uniform "
                                          "beam for a pair of end conditions.")
    p.add_argument("--bc", required=True, help="end conditions 'left-right', e.g. pinned-free "
                   "(bending: free, pinned/supported, clamped, sliding; axial/torsion: free, fixed)")
    p.add_argument("-n", type=int, default=None, help="number of elastic modes (default 5)")
    p.add_argument("--omega-max", type=float, default=None, help="all modes below this circular frequency")
    p.add_argument("--length", type=float, default=1.0)
    p.add_argument("--EI", type=float, default=1.0, help="bending stiffness")
    p.add_argument("--rhoA", type=float, default=1.0, help="mass per length")
    p.add_argument("--EA", type=float, default=1.0, help="axial stiffness")
    p.add_argument("--GJ", type=float, default=1.0, help="torsional stiffness")
    p.add_argument("--rhoIp", type=float, default=1.0, help="polar mass inertia per length")
    p.add_argument("--fem", type=int, default=None, metavar="ELEMENTS",
                   help="finite elements instead of the analytic solution")
    p.add_argument("--kind", default="bending", help="bending (x-y plane), bending_z, axial or torsion")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run_modes)
    return p


register = add_modes_parser


def modes_summary(ms: ModeSet) -> dict:
    """JSON-ready summary of a mode set (the ``--json`` output)."""
    return {"bc": ms.bc_name, "kind": ms.kind.value, "source": ms.source, "length": ms.length,
            "n": ms.n, "beta_l": None if ms.beta_l is None else [float(b) for b in ms.beta_l],
            "omega": [float(w) for w in ms.omega], "rigid_modes": ms.n_rigid,
            "frame": ms.frame.value, "frames": [c.describe() for c in ms.frames],
            "frame_residuals": {k: float(v) for k, v in ms.verify_frames().items()}}


def _table(summary: dict) -> str:
    lines = [f"{summary['kind']} modes, {summary['bc']} ({summary['source']}), length {summary['length']:g}",
             f"rigid modes: {summary['rigid_modes']}   frame: {', '.join(summary['frames'])}",
             f"{'k':>4} {'beta*L':>18} {'omega [rad/s]':>22} {'f [Hz]':>18}"]
    betas = summary["beta_l"] or [None] * summary["n"]
    for k, (b, w) in enumerate(zip(betas, summary["omega"]), start=1):
        bt = f"{b:18.12f}" if b is not None else f"{'-':>18}"
        lines.append(f"{k:4d} {bt} {w:22.10f} {w / (2 * np.pi):18.10f}")
    return "\n".join(lines)


def run_modes(args) -> int:
    """Run ``symflex modes``; user errors print one line to stderr and return 2."""
    try:
        kind = parse_kind(args.kind)
        pair = parse_bc_pair(args.bc, kind)
        n = args.n if (args.n is not None or args.omega_max is not None) else 5
        section = Section(rhoA=args.rhoA, EA=args.EA, EIy=args.EI, EIz=args.EI, GJ=args.GJ, rhoIp=args.rhoIp)
        ms = modes_for_bc(args.length, section, pair, n, kind, fem=args.fem, omega_max=args.omega_max)
        summary = modes_summary(ms)
    except SymflexError as err:
        # the request came from the command line, not from a file
        err = err.with_source("symflex modes") if err.source == "api" else err
        print("symflex: " + " ".join(str(err).split()), file=sys.stderr)
        return EXIT_USER_ERROR
    print(json.dumps(summary, indent=2) if args.json else _table(summary))
    return 0


def main(argv=None) -> int:
    """Stand-alone entry (``python -m symflex.flex.cli modes ...``)."""
    parser = argparse.ArgumentParser(prog="symflex")
    add_modes_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


__all__ = ["add_modes_parser", "register", "run_modes", "modes_for_bc", "modes_summary", "ModeError"]
