r"""SID files: the standard input data of a flexible body (Wallrapp 1994).

A SID file describes a body by Taylor expansions in the modal coordinates
:math:`q`, :math:`M(q) = M_0 + \sum_j M_{1,j} q_j`: the objects

=========  ==========  ==============================================================
object     size        meaning (this module's reading, with :math:`P` of ``BodyData``)
=========  ==========  ==============================================================
refmod     -           ``mass``, ``nelastq`` (number of modes), ``ielastq(k)`` names
frame      nodes       per node: ``origin`` (:math:`c`, :math:`M_1 = \Phi`), ``phi``
                       (:math:`\Phi`), ``psi`` (:math:`\Psi`), ``AP`` (orientation,
                       :math:`M_1 = \tilde\Psi_j`)
mdCM       3 x 1       :math:`m d_C`; :math:`M_{1,j} = \int\phi_j\,dm`
J          3 x 3       inertia about the origin; :math:`M_{1,j} = 2\,\mathrm{tr}(P_{0j})I
                       - P_{0j} - P_{0j}^T`
Ct         nq x 3      :math:`C_t = \int\Phi^T dm`
Cr         nq x 3      :math:`C_r[k] = \int c\times\phi_k\,dm`; :math:`M_1[k, a, l] =
                       (\int\phi_l\times\phi_k\,dm)_a`
Me, Ke, De nq x nq     modal mass, stiffness, damping
Gr         3 x 3 nq    :math:`G_r[:, 3j:3j+3] = 2(\mathrm{tr}(S_j)I - S_j) - \tilde C_{r0,j}`,
                       :math:`S_j` the symmetric part of :math:`P_{0j}`
Ge         nq x 3 nq   :math:`G_e[k, 3j+a] = 2 (\int\phi_j\times\phi_k\,dm)_a`
Oe         nq x 6      :math:`\int\phi_k^T E_i c\,dm`, :math:`M_1[k,i,l] = \int\phi_k^T
                       E_i\phi_l\,dm` with :math:`E_i = \tilde e_a\tilde e_a` (xx, yy,
                       zz) and :math:`\tilde e_a\tilde e_b + \tilde e_b\tilde e_a` (xy, yz, zx)
ksigma     nq x 1      modal forces of reference stresses (zero here)
=========  ==========  ==============================================================

Each object carries ``order``, ``nrow``, ``ncol``, ``nq``, ``nqn``,
``structure`` (3 full, 2 symmetric: the lower triangle, 1 diagonal, 0 as
given) and entries ``m0( i, j) = v``, ``m1( i, j, k) = v`` (1-based). The
layout is that of the SID writers of welib (``welib.yams.sid``), Modelica's
flexible-body libraries and SIMPACK's FEMBS export::

    part / new modal / refmod ... end refmod / new frame / new node = 1 ... end node
    ... end frame / mdCM ... end mdCM / J ... / Ke ... / De ... / end modal / end part

:func:`read_sid` parses such a file (never executes it) and checks it;
:func:`body_data_from_sid` makes :class:`~symflex.flex.invariants.BodyData`
of it (``P`` from ``J``, ``Cr``, ``Oe`` and ``Me``: exact when the file's
first-order terms are); :func:`sid_from_body_data` and :func:`write_sid` write
one for any body data, with full precision (``%.17g``).
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from symflex.atomic import write_text
from symflex.errors import ModeError, SymflexWarning
from symflex.flex.invariants import BodyData, NodeShapes

#: The objects of the modal part, in file order, with (rows, cols) as functions of nq and their structure.
OBJECTS = {
    "mdCM": (lambda n: (3, 1), 3), "J": (lambda n: (3, 3), 2), "Ct": (lambda n: (n, 3), 3),
    "Cr": (lambda n: (n, 3), 3), "Me": (lambda n: (n, n), 2), "Gr": (lambda n: (3, 3 * n), 3),
    "Ge": (lambda n: (n, 3 * n), 3), "Oe": (lambda n: (n, 6), 3), "ksigma": (lambda n: (n, 1), 3),
    "Ke": (lambda n: (n, n), 2), "De": (lambda n: (n, n), 3),
}
REQUIRED = ("mdCM", "J", "Ct", "Cr", "Me", "Ke")
NODE_OBJECTS = ("origin", "phi", "psi", "AP", "sigma")
#: Voigt pairs of Oe: (a, b) with E = e~_a e~_a for a == b, e~_a e~_b + e~_b e~_a otherwise.
OE_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (2, 0))
#: Largest SID file read (bytes).
MAX_SID_BYTES = 512 * 1024 * 1024


@dataclass
class Taylor:
    """One Taylor-expanded matrix: :math:`M(q) = M_0 + \\sum_j M_1[:, :, j] q_j`."""

    name: str
    order: int
    nrow: int
    ncol: int
    nq: int
    nqn: int = 0
    structure: int = 3
    M0: np.ndarray = None
    M1: np.ndarray = None

    def __post_init__(self):
        if self.M0 is None:
            self.M0 = np.zeros((self.nrow, self.ncol))
        if self.M1 is None:
            self.M1 = np.zeros((self.nrow, self.ncol, self.nq))


@dataclass
class SIDNode:
    """A node of the SID's frame: its number, reference frame name and node objects."""

    number: int
    rframe: str = "body ref"
    objects: dict = field(default_factory=dict)


@dataclass
class SID:
    """The contents of a SID file (the modal part of one body)."""

    mass: float
    nq: int
    names: list
    nodes: list
    objects: dict
    source: str = "api"

    def node(self, number: int) -> SIDNode:
        for nd in self.nodes:
            if nd.number == number:
                return nd
        raise KeyError(number)


# --------------------------------------------------------------------------------------- writing
def _skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _vex(X) -> np.ndarray:
    """:math:`(X_{12}-X_{21}, X_{20}-X_{02}, X_{01}-X_{10})`: :math:`\\int u\\times w\\,dm` for :math:`X = \\int u w^T dm`."""
    return np.array([X[1, 2] - X[2, 1], X[2, 0] - X[0, 2], X[0, 1] - X[1, 0]])


def _antisym(v) -> np.ndarray:
    """The antisymmetric matrix whose :func:`_vex` is ``v``."""
    return 0.5 * np.array([[0.0, v[2], -v[1]], [-v[2], 0.0, v[0]], [v[1], -v[0], 0.0]])


def _E(a: int, b: int) -> np.ndarray:
    if a == b:
        return _skew(np.eye(3)[a]) @ _skew(np.eye(3)[a])
    return _skew(np.eye(3)[a]) @ _skew(np.eye(3)[b]) + _skew(np.eye(3)[b]) @ _skew(np.eye(3)[a])


def sid_from_body_data(bd: BodyData, points: list[str] | None = None) -> SID:
    """The SID objects of body data (see the module docstring for each object's formula).

    ``points`` (default: all named nodes, sorted) become frame nodes 1, 2, ...
    in that order.
    """
    n = bd.n
    P = np.asarray(bd.P)
    J_rot = np.zeros((3 + n, 3 + n)) if bd.J_rot is None else np.asarray(bd.J_rot)
    P0 = [P[:, :, 0, k + 1] for k in range(n)]
    obj = {name: Taylor(name, 1 if name in ("mdCM", "J", "Cr", "Oe") else 0, *OBJECTS[name][0](n), n,
                        structure=OBJECTS[name][1]) for name in OBJECTS}
    obj["mdCM"].M0[:, 0] = bd.F[:, 0]
    obj["J"].M0 = bd.inertia_origin
    obj["Ct"].M0 = bd.F[:, 1:].T.copy()
    obj["Me"].M0 = np.asarray(bd.Me, dtype=float).copy()
    obj["Ke"].M0 = np.asarray(bd.Ke, dtype=float).copy()
    obj["De"].M0 = np.asarray(bd.De, dtype=float).copy()
    for j in range(n):
        obj["mdCM"].M1[:, 0, j] = bd.F[:, j + 1]
        obj["J"].M1[:, :, j] = 2 * np.trace(P0[j]) * np.eye(3) - P0[j] - P0[j].T
        cr0 = _vex(P0[j]) + J_rot[:3, 3 + j]          # the whole zero-order coupling, rotary inertia included
        obj["Cr"].M0[j] = cr0
        # gyroscopic coefficient of omega, eta_dot_j in the rotational equation: 2 (tr S I - S) from the
        # symmetric part S of P_0j, -C_r0~ from the coupling (the antisymmetric part and J_rot together)
        S = 0.5 * (P0[j] + P0[j].T)
        obj["Gr"].M0[:, 3 * j:3 * j + 3] = 2 * (np.trace(S) * np.eye(3) - S) - _skew(cr0)
        for i, (a, b) in enumerate(OE_PAIRS):
            obj["Oe"].M0[j, i] = np.sum(_E(a, b) * P0[j].T)
        for k in range(n):
            Pkj, Pjk = P[:, :, k + 1, j + 1], P[:, :, j + 1, k + 1]
            obj["Cr"].M1[k, :, j] = _vex(Pjk)
            obj["Ge"].M0[k, 3 * j:3 * j + 3] = 2 * _vex(Pjk)
            for i, (a, b) in enumerate(OE_PAIRS):
                obj["Oe"].M1[k, i, j] = np.sum(_E(a, b) * Pkj)
    names = [f"Mode {k + 1}: {w / (2 * np.pi):.6g} Hz" for k, w in enumerate(np.asarray(bd.omega, float))]
    nodes = []
    for number, name in enumerate(points if points is not None else sorted(bd.nodes), start=1):
        nd = bd.nodes[name]
        origin = Taylor("origin", 1, 3, 1, n)
        origin.M0[:, 0] = nd.c
        origin.M1[:, 0, :] = nd.Phi
        ap = Taylor("AP", 1, 3, 3, n, M0=np.eye(3))
        for j in range(n):
            ap.M1[:, :, j] = _skew(nd.Psi[:, j])
        nodes.append(SIDNode(number, "body ref", {"origin": origin, "phi": Taylor("phi", 0, 3, n, n, M0=nd.Phi.copy()),
                                                  "psi": Taylor("psi", 0, 3, n, n, M0=nd.Psi.copy()), "AP": ap}))
    return SID(float(bd.mass), n, names, nodes, obj)


def _taylor_lines(t: Taylor) -> list[str]:
    lines = [t.name, f"    order        = {t.order}", f"    nrow         = {t.nrow}", f"    ncol         = {t.ncol}",
             f"    nq           = {t.nq}", f"    nqn          = {t.nqn}", f"    structure    = {t.structure}"]
    for i in range(t.nrow):
        for j in range(t.ncol):
            if (t.structure == 2 and j > i) or (t.structure == 1 and i != j):
                continue
            lines.append(f"    m0( {i + 1}, {j + 1})    = {t.M0[i, j]:.17g}")
    if t.order >= 1:
        for i in range(t.nrow):
            for j in range(t.ncol):
                for k in range(t.nq):
                    lines.append(f"    m1( {i + 1}, {j + 1}, {k + 1})    = {t.M1[i, j, k]:.17g}")
    return lines + [f"end {t.name}"]


def sid_text(sid: SID) -> str:
    """The SID file of ``sid`` (the layout of the module docstring, values with 17 digits)."""
    lines = ["part", "new modal", "refmod", f"    mass           = {sid.mass:.17g}", f"    nelastq        = {sid.nq}"]
    lines += [f"    ielastq({k + 1}) = {name}" for k, name in enumerate(sid.names)]
    lines += ["end refmod", "", "new frame"]
    for nd in sid.nodes:
        lines += [f"new node = {nd.number}", f"rframe = {nd.rframe}"]
        for key in NODE_OBJECTS:
            if key in nd.objects:
                lines += _taylor_lines(nd.objects[key])
        lines.append("end node")
    lines.append("end frame")
    for name in OBJECTS:
        lines += _taylor_lines(sid.objects[name])
    lines += ["end modal", "end part"]
    return "\n".join(lines) + "\n"


def write_sid(bd: BodyData, path, points: list[str] | None = None) -> Path:
    """Write the SID file of body data (atomically); the nodes are ``points`` (default: all, sorted)."""
    path = Path(path)
    write_text(path, sid_text(sid_from_body_data(bd, points)))
    return path


# --------------------------------------------------------------------------------------- reading
_ENTRY = re.compile(r"^m([01])\(\s*(\d+)\s*,\s*(\d+)\s*(?:,\s*(\d+)\s*)?\)\s*=\s*(\S+)\s*$", re.IGNORECASE)
_KEY = re.compile(r"^([A-Za-z_][\w()\s,]*?)\s*=\s*(.*)$")


class _Lines:
    """The file's lines without blanks and comments, with their numbers, for error messages."""

    def __init__(self, text: str, source: str):
        self.items = []
        for number, raw in enumerate(text.splitlines(), start=1):
            line = raw.strip()
            if not line or line.startswith(("!", "#", "//", "%")):
                continue
            self.items.append((number, line))
        self.pos = 0
        self.source = source

    def fail(self, what: str, fix: str, number: int | None = None) -> ModeError:
        if number is None:
            number = self.items[min(self.pos, len(self.items) - 1)][0] if self.items else 0
        return ModeError(what, source=self.source, item=f"line {number}", fix=fix)

    def next(self, inside: str) -> tuple[int, str]:
        if self.pos >= len(self.items):
            last = self.items[-1][0] if self.items else 0
            raise ModeError(f"the file ends inside {inside!r}: the SID file is cut short", source=self.source,
                            item=f"line {last}", fix="give the complete SID file (every block closed by its 'end')")
        self.pos += 1
        return self.items[self.pos - 1]

    def expect(self, word: str, inside: str) -> None:
        number, line = self.next(inside)
        if line.lower() != word.lower():
            raise self.fail(f"expected {word!r}, found {line!r}", fix="check the SID file's layout", number=number)


def _number(text: str, lines: _Lines, number: int) -> float:
    try:
        value = float(text.replace("D", "E").replace("d", "e"))
    except ValueError:
        raise lines.fail(f"not a number: {text!r}", fix="write numbers, e.g. 1.5e-3", number=number) from None
    if not np.isfinite(value):
        raise lines.fail(f"not a finite number: {text!r}", fix="write finite numbers", number=number)
    return value


def _whole(text: str, lines: _Lines, number: int) -> int:
    value = _number(text, lines, number)
    if value != int(value) or value < 0:
        raise lines.fail(f"expected a whole number, got {text!r}", fix="write e.g. nq = 2", number=number)
    return int(value)


def _read_taylor(lines: _Lines, name: str) -> Taylor:
    head = {}
    entries = []
    while True:
        number, line = lines.next(name)
        if line.lower() == f"end {name}".lower():
            break
        m = _ENTRY.match(line)
        if m:
            entries.append((number, m))
            continue
        k = _KEY.match(line)
        if not k or k.group(1).strip().lower() not in ("order", "nrow", "ncol", "nq", "nqn", "structure"):
            raise lines.fail(f"unexpected line in {name!r}: {line!r}", fix="check the SID file's layout", number=number)
        head[k.group(1).strip().lower()] = _whole(k.group(2), lines, number)
    missing = [k for k in ("order", "nrow", "ncol", "nq") if k not in head]
    if missing:
        raise lines.fail(f"{name!r} lacks {missing[0]!r}", fix="give order, nrow, ncol, nq (and structure)")
    t = Taylor(name, head["order"], head["nrow"], head["ncol"], head["nq"], head.get("nqn", 0), head.get("structure", 3))
    for number, m in entries:
        which, i, j, k, value = m.group(1), int(m.group(2)) - 1, int(m.group(3)) - 1, m.group(4), m.group(5)
        if not (0 <= i < t.nrow and 0 <= j < t.ncol):
            raise lines.fail(f"{name}: entry ({i + 1}, {j + 1}) outside {t.nrow} x {t.ncol}", number=number,
                             fix="check nrow and ncol")
        v = _number(value, lines, number)
        if which == "0":
            t.M0[i, j] = v
            if t.structure == 2 and i != j:
                t.M0[j, i] = v
        else:
            if k is None or not 0 <= int(k) - 1 < t.nq:
                raise lines.fail(f"{name}: m1 entry without a valid third index (nq = {t.nq})", number=number,
                                 fix="write m1( i, j, k) with 1 <= k <= nq")
            t.M1[i, j, int(k) - 1] = v
            if t.structure == 2 and i != j:
                t.M1[j, i, int(k) - 1] = v
    return t


def read_sid(path) -> SID:
    """Parse and check a SID file.

    Raises
    ------
    ModeError
        One line naming the file and the line: a file cut short, an unknown
        block, an entry outside its matrix, objects of different ``nq``, a
        required object (refmod, mdCM, J, Ct, Cr, Me, Ke) missing, no nodes.
    """
    path = Path(path)
    source = str(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_SID_BYTES + 1)
    except OSError as exc:
        raise ModeError(f"cannot read the SID file ({exc.strerror})", source=source, item="structure",
                        fix="check the path") from None
    if len(data) > MAX_SID_BYTES:
        raise ModeError("larger than 512 MiB: not a SID file", source=source, item="structure", fix="give the SID file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        try:
            text = data.decode("latin-1")
        except UnicodeDecodeError:  # pragma: no cover (latin-1 decodes every byte)
            raise ModeError("not a text file", source=source, item="structure", fix="give the SID file") from None
    if "\x00" in text:
        raise ModeError("a binary file, not a SID text file", source=source, item="structure", fix="give the SID file")
    lines = _Lines(text, source)
    lines.expect("part", "part")
    lines.expect("new modal", "part")
    mass, nq, names, nodes, objects = None, None, {}, [], {}
    while True:
        number, line = lines.next("modal")
        low = line.lower()
        if low == "end modal":
            break
        if low == "refmod":
            while True:
                number, line = lines.next("refmod")
                if line.lower() == "end refmod":
                    break
                k = _KEY.match(line)
                if not k:
                    raise lines.fail(f"unexpected line in 'refmod': {line!r}", fix="write key = value", number=number)
                key = k.group(1).replace(" ", "").lower()
                if key == "mass":
                    mass = _number(k.group(2), lines, number)
                elif key == "nelastq":
                    nq = _whole(k.group(2), lines, number)
                elif key.startswith("ielastq"):
                    names[key] = k.group(2).strip()
            continue
        if low == "new frame":
            while True:
                number, line = lines.next("frame")
                if line.lower() == "end frame":
                    break
                k = _KEY.match(line)
                if not k or k.group(1).strip().lower() != "new node":
                    raise lines.fail(f"expected 'new node = <n>' in 'frame', found {line!r}", number=number,
                                     fix="check the SID file's layout")
                node = SIDNode(_whole(k.group(2), lines, number))
                while True:
                    number, line = lines.next(f"node {node.number}")
                    if line.lower() == "end node":
                        break
                    k = _KEY.match(line)
                    if k and k.group(1).strip().lower() == "rframe":
                        node.rframe = k.group(2).strip()
                        continue
                    key = next((o for o in NODE_OBJECTS if o.lower() == line.lower()), None)
                    if key is None:
                        raise lines.fail(f"unknown node object {line!r}", number=number,
                                         fix=f"use {', '.join(NODE_OBJECTS)}")
                    node.objects[key] = _read_taylor(lines, line)
                nodes.append(node)
            continue
        key = next((o for o in OBJECTS if o.lower() == low), None)
        if key is None:
            raise lines.fail(f"unknown SID object {line!r}", number=number, fix=f"use {', '.join(OBJECTS)}")
        objects[key] = _read_taylor(lines, line)
    lines.expect("end part", "part")
    if mass is None or nq is None:
        raise lines.fail("the file has no refmod with mass and nelastq", fix="give refmod: mass = ..., nelastq = ...")
    if not mass > 0:
        raise lines.fail(f"refmod mass = {mass} must be positive", fix="give the body's mass")
    for name in REQUIRED:
        if name not in objects:
            raise lines.fail(f"the file has no {name!r}", fix=f"give the SID objects {', '.join(REQUIRED)}")
    for name, t in list(objects.items()) + [(f"node {nd.number} {k}", t) for nd in nodes for k, t in nd.objects.items()]:
        want = OBJECTS[name][0](nq) if name in OBJECTS else None
        if name.endswith(" phi") or name.endswith(" psi"):
            want = (3, nq)
        if want is not None and (t.nrow, t.ncol) != want:
            raise lines.fail(f"{name} is {t.nrow} x {t.ncol}, expected {want[0]} x {want[1]} for nelastq = {nq}",
                             fix="check nrow, ncol against nelastq")
        if t.order >= 1 and t.nq != nq:
            raise lines.fail(f"{name} has nq = {t.nq} but nelastq = {nq}", fix="give every object the body's nq")
    if not nodes:
        raise lines.fail("the file has no frame nodes", fix="give the nodes where joints attach (new frame)")
    for nd in nodes:
        for key in ("origin", "phi", "psi"):
            if key not in nd.objects:
                raise lines.fail(f"node {nd.number} has no {key!r}", fix="give origin, phi and psi of every node")
    order = [names.get(f"ielastq({k + 1})", f"mode {k + 1}") for k in range(nq)]
    return SID(float(mass), nq, order, nodes, objects, source)


_CACHE: dict = {}


def load_sid(path) -> SID:
    """:func:`read_sid`, remembered per file (path, size and modification time)."""
    p = Path(path)
    try:
        stat = p.stat()
        key = (str(p.resolve()), stat.st_size, stat.st_mtime_ns)
    except OSError:
        return read_sid(p)
    if key not in _CACHE:
        if len(_CACHE) > 8:
            _CACHE.clear()
        _CACHE[key] = read_sid(p)
    return _CACHE[key]


def sid_is_planar(sid: SID) -> bool:
    """The SID's modes move in the x-y plane only (no u_z, theta_x, theta_y at the nodes, no C_t along z)."""
    scale = max([np.abs(nd.objects["phi"].M0).max(initial=0.0) for nd in sid.nodes] + [1e-300])
    off = [np.abs(nd.objects["phi"].M0[2]).max(initial=0.0) for nd in sid.nodes]
    off += [np.abs(nd.objects["psi"].M0[:2]).max(initial=0.0) for nd in sid.nodes]
    return max(off, default=0.0) <= 1e-12 * scale and np.abs(sid.objects["Ct"].M0[:, 2]).max(initial=0.0) <= 1e-12 * max(
        np.abs(sid.objects["Ct"].M0).max(initial=0.0), 1e-300)


def body_data_from_sid(sid: SID, points: dict) -> BodyData:
    """Body data of a SID file's body; ``points`` maps names to node numbers of its frame.

    :math:`P_{00} = \\tfrac12\\mathrm{tr}(J_0) I - J_0`; the symmetric part of
    :math:`P_{0k}` from ``J``'s first order, its antisymmetric part from
    ``Cr``; :math:`P_{kl}` from ``Oe``'s first order (symmetric part) and
    ``Cr``'s (antisymmetric part); what ``Me`` holds beyond :math:`\\mathrm{tr}
    P_{kl}` (rotary inertia) is ``J_rot``.
    """
    n = sid.nq
    o = sid.objects
    P = np.zeros((3, 3, n + 1, n + 1))
    J0 = o["J"].M0
    P[:, :, 0, 0] = 0.5 * np.trace(J0) * np.eye(3) - J0
    for k in range(n):
        J1 = o["J"].M1[:, :, k] if o["J"].order >= 1 else np.zeros((3, 3))
        S = 0.25 * np.trace(J1) * np.eye(3) - 0.5 * J1
        A = _antisym(o["Cr"].M0[k])
        P[:, :, 0, k + 1] = S + A
        P[:, :, k + 1, 0] = (S + A).T
    sym = _second_moments(sid)
    for k in range(n):
        for l in range(n):
            anti = _antisym(o["Cr"].M1[l, :, k]) if o["Cr"].order >= 1 else np.zeros((3, 3))
            P[:, :, k + 1, l + 1] = sym[k][l] + anti
    Me = 0.5 * (o["Me"].M0 + o["Me"].M0.T)
    Ke = 0.5 * (o["Ke"].M0 + o["Ke"].M0.T)
    De = o["De"].M0 if "De" in o else np.zeros((n, n))
    F = np.zeros((3, n + 1))
    F[:, 0] = o["mdCM"].M0[:, 0]
    F[:, 1:] = o["Ct"].M0.T
    J_rot = np.zeros((3 + n, 3 + n))
    J_rot[3:, 3:] = Me - np.einsum("iikl->kl", P[:, :, 1:, 1:])
    lam = np.linalg.eigvals(np.linalg.solve(Me, Ke)).real if n else np.zeros(0)
    nodes = {}
    for name, number in points.items():
        nd = sid.node(number)
        nodes[name] = NodeShapes(nd.objects["origin"].M0[:, 0].copy(), nd.objects["phi"].M0.copy(),
                                 nd.objects["psi"].M0.copy())
    return BodyData(sid.mass, F, P, Me, Ke, De, np.sqrt(np.maximum(np.sort(lam), 0.0)), nodes,
                    J_rot if n else None, "sid")


def _second_moments(sid: SID) -> list:
    r"""The symmetric part of :math:`\int\phi_k\phi_l^T dm` (3 x 3 per pair k, l).

    From ``Oe``'s first order, :math:`O_1[k, i, l] = \mathrm{tr}(E_i P_{kl})`,
    when it is a mass moment: positive semi-definite diagonal blocks with
    traces near ``Me`` (below 1.5 ``Me``). A file whose ``Oe`` also holds geometric
    stiffening terms (welib's Beam2SID adds them) is not: then the moments are
    estimated from the frame nodes' shapes, equal masses at the nodes scaled
    to ``Me`` (warned).
    """
    n = sid.nq
    o = sid.objects
    Me = o["Me"].M0
    Es = [_E(a, b) for a, b in OE_PAIRS]
    basis = np.array([[np.sum(E * S) for E in Es] for S in _sym_basis()]).T      # 6 x 6: Oe column <- sym entries
    if "Oe" in o and o["Oe"].order >= 1:
        sym = [[_from_sym(np.linalg.solve(basis, o["Oe"].M1[k, :, l])) for l in range(n)] for k in range(n)]
        # a mass moment: PSD diagonal blocks, traces near Me (Me may hold rotary inertia on top; a lumped
        # approximation may exceed it by its error, a few per cent)
        consistent = all(np.trace(sym[k][k]) <= 1.5 * Me[k, k] and
                         np.linalg.eigvalsh(sym[k][k]).min() >= -1e-6 * max(Me[k, k], 1e-300) for k in range(n))
        if consistent:
            return sym
        why = "its first-order Oe is not a mass moment (geometric-stiffening terms?)"
    else:
        why = "it has no first-order Oe"
    warnings.warn(f"{sid.source}: {why}: the deformation-dependent inertia int phi_k phi_l^T dm is estimated "
                  "from the frame nodes' shapes (equal node masses scaled to Me)", SymflexWarning, stacklevel=3)
    Q = [[sum(np.outer(nd.objects["phi"].M0[:, k], nd.objects["phi"].M0[:, l]) for nd in sid.nodes)
          for l in range(n)] for k in range(n)]
    total = sum(np.trace(Q[k][k]) for k in range(n))
    c = sum(Me[k, k] for k in range(n)) / total if total > 0 else 0.0
    return [[c * 0.5 * (Q[k][l] + Q[k][l].T) for l in range(n)] for k in range(n)]


def _sym_basis() -> list[np.ndarray]:
    out = []
    for i in range(3):
        e = np.zeros((3, 3)); e[i, i] = 1.0
        out.append(e)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        e = np.zeros((3, 3)); e[i, j] = e[j, i] = 1.0
        out.append(e)
    return out


def _from_sym(c: np.ndarray) -> np.ndarray:
    return sum(ci * S for ci, S in zip(c, _sym_basis()))
