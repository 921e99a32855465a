"""``symflex modes``: mode shapes, of a model's flexible bodies or of one beam.

Two forms in one command:

* ``symflex modes MODEL.toml [--json]``: per flexible body and requested
  deformation kind, the end conditions the boundary-condition rule chose
  (with their reasons, overrides marked) and the frequencies of the mode set
  built from them (:func:`symflex.pipeline.beam_mode_sets`); per FE body the
  interface conditions, the frame they imply with the residuals that verify
  it, and the frequencies (:func:`symflex.pipeline.fe_modes`); with
  ``--sid OUT.sid [--body NAME]`` also the SID file of a flexible body
  (:func:`symflex.flex.sid.write_sid`; its nodes are the body's points);
* ``symflex modes --bc LEFT-RIGHT -n N [...]``: one uniform beam, handled by
  :func:`symflex.flex.cli.run_modes` (see its options).
"""

from __future__ import annotations

import argparse
import json
import warnings

import numpy as np

from pathlib import Path

from symflex.boundary import BoundaryWarning, choose, is_sid
from symflex.commands.bcs import fe_dict
from symflex.errors import ModeError
from symflex.flex import cli as flex_cli
from symflex.model import FEBody, System, load_model
from symflex.flex.sid import write_sid
from symflex.pipeline import beam_mode_sets, fe_modes, flexible_invariants, sid_body_data
from symflex.topology import analyse


def register(subparsers) -> None:
    """Add the ``modes`` subcommand (both forms)."""
    p = flex_cli.add_modes_parser(subparsers)
    # The model-file form needs no --bc: the flex parser's requirement moves into run().
    for action in p._actions:
        if action.dest == "bc":
            action.required = False
            action.help = "(beam form) " + action.help
    p.add_argument("model", nargs="?", default=None,
                   help="model file (TOML): modes of every flexible body by the rule; without it, give --bc")
    p.add_argument("--sid", metavar="OUT.sid", default=None,
                   help="(model form) write the SID file (standard input data) of a flexible body")
    p.add_argument("--body", default=None, help="(model form, with --sid) the flexible body (default: the only one)")
    p.usage = "symflex modes MODEL.toml [--json] | symflex modes --bc LEFT-RIGHT [-n N] [options]"
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.model is None:
        if args.bc is None:
            raise ModeError("give a model file or --bc LEFT-RIGHT", item="modes",
                            fix="symflex modes MODEL.toml, or symflex modes --bc pinned-free -n 5")
        return flex_cli.run_modes(args)
    if args.bc is not None:
        raise ModeError("--bc is for a single beam; a model file's conditions come from the rule",
                        source=args.model, item="--bc", fix="drop --bc, or set overrides in the model file")
    system = load_model(args.model)
    if args.sid is not None:
        target = Path(args.sid)
        if target.suffix.lower() != ".sid" or not target.resolve().parent.is_dir():
            raise ModeError("the SID file must end in .sid, in a directory that exists", source=args.sid,
                            item="--sid", fix="give e.g. --sid out/rod.sid (create the directory first)")
    doc = model_modes(system)
    if args.sid is not None:
        doc["sid"] = write_body_sid(system, args.sid, args.body)
    print(json.dumps(doc, indent=2) if args.json else as_text(doc))
    return 0


def write_body_sid(system: System, path, body: str | None = None) -> dict:
    """Write the SID file of one flexible body (beam or FE body) with the modes the rule chooses.

    Its frame nodes are the body's points, sorted by name, numbered from 1.
    """
    names = [b.name for b in system.elastic_bodies]
    if body is None:
        if len(names) != 1:
            raise ModeError(f"the model has {len(names)} flexible bodies: which one's SID?", source=system.source,
                            item="--body", fix="name it: --body " + (" | ".join(names) or "(none)"))
        body = names[0]
    if body not in names:
        raise ModeError(f"no flexible body {body!r}", source=system.source, item="--body",
                        fix="use one of: " + (", ".join(names) or "(none)"))
    data = flexible_invariants(system)[body]
    points = sorted(data.nodes)
    write_sid(data, path, points)
    return {"file": str(path), "body": body, "nq": data.n, "mass": data.mass,
            "nodes": {name: k for k, name in enumerate(points, start=1)}}


def model_modes(system: System) -> dict:
    """Per flexible body: the rule's conditions and the mode sets built from them."""
    topology = analyse(system)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", BoundaryWarning)
        choice = choose(system, topology)
    bodies = []
    for beam in system.elastic_bodies:
        boundary = choice.body(beam.name)
        if isinstance(beam, FEBody):
            bodies.append(_fe_entry(system, beam, boundary))
            continue
        sets = []
        for ms in beam_mode_sets(beam, choice, system):
            ends = [{"point": e.point, "x": e.x, "joint": e.joint, "bc": e.bc.value, "reason": e.reason,
                     "overridden": e.overridden} for e in boundary.of_kind(ms.kind)]
            sets.append({**flex_cli.modes_summary(ms), "ends": ends})
        bodies.append({"name": beam.name, "type": "beam", "length": beam.length, "mode_sets": sets,
                       "warnings": list(boundary.warnings)})
    return {"model": system.name, "source": system.source, "bodies": bodies,
            "warnings": [str(w.message) for w in caught]}


def _fe_entry(system: System, body: FEBody, boundary) -> dict:
    """An FE body's conditions, the verified frame and the frequencies of its Ritz vectors."""
    if is_sid(body):
        data = sid_body_data(system, body)
        return {**fe_dict(boundary), "method": "sid", "n": data.n, "omega": [float(w) for w in data.omega],
                "frame_check": {}}
    sm = fe_modes(system, body, boundary)
    check = sm.verify_frame()
    return {**fe_dict(boundary), "method": sm.method, "n": sm.n, "omega": [float(w) for w in sm.omega],
            "frame_check": {k: float(v) for k, v in check.items() if k != "frame"}}


def _fe_text(body: dict) -> list[str]:
    check = ("(verified: " + ", ".join(f"{k} {v:.1e}" for k, v in body["frame_check"].items()) + ")"
             if body["frame_check"] else "(the SID file's modes)")
    lines = ["", f"body {body['name']} (FE structure {body['structure']}{', planar' if body['planar'] else ''})",
             f"  {body['method']}: {body['n']} modes, {body['rigid_modes']} rigid modes left, frame: "
             f"{body['frame']} {check}"]
    for c in body["interfaces"]:
        mark = "*" if c["overridden"] else ""
        at = ", ".join(f"{v:g}" for v in c["position"])
        lines.append(f"    {c['point']} (at [{at}], {c['n_nodes']} nodes, joint {c['joint'] or '-'}): "
                     f"{c['bc']}{mark}  {c['reason']}")
    lines.append(f"    {'k':>3} {'omega [rad/s]':>16} {'f [Hz]':>14}")
    for k, w in enumerate(body["omega"], start=1):
        lines.append(f"    {k:3d} {w:16.6f} {w / (2 * np.pi):14.6f}")
    lines += [f"  warning: {w}" for w in body["warnings"]]
    return lines


def as_text(doc: dict) -> str:
    """The readable report of the model form."""
    lines = [f"model {doc['model']!r} ({doc['source']})"]
    if not doc["bodies"]:
        lines.append("  (no flexible bodies)")
    for body in doc["bodies"]:
        if body["type"] == "fe":
            lines += _fe_text(body)
            continue
        lines += ["", f"body {body['name']} (length {body['length']:g})"]
        if not body["mode_sets"]:
            lines.append("  (no modes requested)")
        for s in body["mode_sets"]:
            lines.append(f"  {s['kind']}: {s['bc']} ({s['source']}), {s['n']} modes, "
                         f"{s['rigid_modes']} rigid modes left, frame: {', '.join(s['frames']) or '-'}")
            for e in s["ends"]:
                mark = "*" if e["overridden"] else ""
                lines.append(f"    {e['point']} (x = {e['x']:g}, joint {e['joint'] or '-'}): "
                             f"{e['bc']}{mark}  {e['reason']}")
            betas = s["beta_l"] or [None] * s["n"]
            lines.append(f"    {'k':>3} {'beta*L':>14} {'omega [rad/s]':>16} {'f [Hz]':>14}")
            for k, (b, w) in enumerate(zip(betas, s["omega"]), start=1):
                bt = f"{b:14.8f}" if b is not None else f"{'-':>14}"
                lines.append(f"    {k:3d} {bt} {w:16.6f} {w / (2 * np.pi):14.6f}")
        lines += [f"  warning: {w}" for w in body["warnings"]]
    lines += [f"warning: {w}" for w in doc["warnings"] if all(w not in b["warnings"] for b in doc["bodies"])]
    if any(e["overridden"] for b in doc["bodies"] for s in b.get("mode_sets", ()) for e in s["ends"]) or any(
            c["overridden"] for b in doc["bodies"] for c in b.get("interfaces", ())):
        lines.append("(* set by an override)")
    if "sid" in doc:
        sid = doc["sid"]
        nodes = ", ".join(f"{k} = node {v}" for k, v in sid["nodes"].items())
        lines.append(f"wrote {sid['file']}: SID of {sid['body']} ({sid['nq']} modes; {nodes})")
    return "\n".join(lines)


__all__ = ["register", "run", "model_modes", "as_text"]
