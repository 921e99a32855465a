"""TOML model files: read them into a :class:`~symflex.model.system.System`.

The schema is documented in ``docs/model_file.md``. Every error names the file
and the item (``bodies.rod.length``), and says how to fix it.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from symflex.errors import ModelError
from symflex.model.elements import (BeamSection, Driver, FEBody, FEModes, FlexibleBeam, Force, Ground, Input,
                                    InputKind, Joint, ModeRequest, PiecewiseSection, RigidBody, SpringDamper)
from symflex.model.kinds import DeformationKind, JointKind, ModeMethod
from symflex.model.system import INTEGRATORS, PublishedTables, SimulationSettings, StudySettings, System, study_value

_TOP_KEYS = {"name", "gravity", "parameters", "bodies", "joints", "drivers", "springs", "forces",
             "initial", "initial_speeds", "fixed_initial", "planar", "simulation", "study", "description", "outputs",
             "inputs"}
_INPUT_KEYS = {"name", "kind", "joint", "coordinate", "at", "start", "unit"}
_OUTPUT_KEYS = {"points", "coordinates", "speeds", "reactions", "modal"}
_BODY_KEYS = {
    "ground": {"name", "type", "points"},
    "rigid": {"name", "type", "mass", "com", "inertia", "points"},
    "beam": {"name", "type", "length", "points", "modes", "rhoA", "EI", "EIz", "EIy", "EA", "GJ", "rhoIp",
             "E", "G", "rho", "A", "Iz", "Iy", "Ip", "sections"},
    "fe": {"name", "type", "structure", "points", "modes"},
}
_FE_MODE_KEYS = {"count", "method", "damping_ratio", "override", "static_points"}
_MODE_OPTIONS = {"fem_elements", "damping_ratio", "stiffening", "override", "method", "static_points", "functions"}
_MODE_KEYS = _MODE_OPTIONS | {k.value for k in DeformationKind}
_JOINT_KEYS = {"name", "kind", "parent", "child", "axis", "axis2", "child_axis", "child_axis2"}
_SIM_KEYS = {"t_end", "n_out", "reltol", "abstol", "integrator", "max_steps"}
_STUDY_KEYS = {"name", "body", "sets", "other", "modes", "t_end", "n_out", "threshold", "stiffening", "static",
               "probe", "reference", "frame", "angle_rate", "published"}
_PUBLISHED_KEYS = {"label", "threshold", "A", "B", "C"}


def load_model(path: str | Path) -> System:
    """Read a TOML model file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    System

    Raises
    ------
    ModelError
        For a file that cannot be read or parsed, or a malformed item; the
        message names the file and the item.
    """
    path = Path(path)
    source = str(path)
    text = read_model_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(f"not valid TOML: {exc}", source=source,
                         fix="correct the TOML syntax at that line") from None
    try:
        return system_from_dict(data, source=source, default_name=path.stem, base=path.parent)
    except ModelError as err:
        raise err.with_source(source) from None


#: Largest model file read (bytes). A model file is a few kilobytes; the cap
#: keeps a wrong argument (``/dev/zero``, a disk image) from filling memory.
MAX_FILE_BYTES = 16 * 1024 * 1024

#: Byte-order marks, longest first (the UTF-32 LE mark begins with the UTF-16 LE one).
_BOMS = ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"), (b"\xef\xbb\xbf", "UTF-8"),
         (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16"))


def read_model_text(path: Path) -> str:
    """The text of a model file: UTF-8 without a byte-order mark, at most :data:`MAX_FILE_BYTES`.

    A file that starts with a byte-order mark is refused with a message that
    names the mark: Python's TOML reader (:mod:`tomllib`) does not accept a
    UTF-8 BOM, and a file it refuses is not silently read here either; a
    UTF-16 or UTF-32 file is not UTF-8 at all. A file
    that is not UTF-8 (a binary file, a Latin-1 text) is refused with the
    offset of the first bad byte.

    Raises
    ------
    ModelError
        Naming the file, what is wrong and how to fix it.
    """
    source = str(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ModelError(f"cannot read the model file ({exc.strerror})", source=source,
                         fix="check the path") from None
    if len(data) > MAX_FILE_BYTES:
        raise ModelError(f"larger than {MAX_FILE_BYTES // 2**20} MiB: not a model file", source=source,
                         fix="give the TOML model file (see docs/model_file.md)")
    for mark, encoding in _BOMS:
        if data.startswith(mark):
            if encoding == "UTF-8":
                raise ModelError("the file starts with a UTF-8 byte-order mark (BOM), which the TOML reader refuses",
                                 source=source, item="byte 0",
                                 fix="save the file as UTF-8 without BOM (an editor's encoding option, "
                                     "or: sed -i '1s/^\\xEF\\xBB\\xBF//' FILE)")
            raise ModelError(f"the file starts with a {encoding} byte-order mark (BOM): it is {encoding} text, "
                             "not UTF-8", source=source, item="byte 0",
                             fix=f"save the file as UTF-8 (an editor's encoding option, or: "
                                 f"iconv -f {encoding} -t UTF-8 FILE > NEW.toml)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ModelError(f"not UTF-8 text: byte 0x{data[exc.start]:02x} at offset {exc.start} (line {line}) "
                         "cannot be decoded; a binary file?", source=source, item=f"byte {exc.start}",
                         fix="give the TOML model file, saved as UTF-8 (see docs/model_file.md)") from None


def system_from_dict(data: dict[str, Any], *, source: str = "api", default_name: str = "model",
                     base: str | Path | None = None) -> System:
    """Build a :class:`System` from the parsed contents of a model file.

    ``base`` is the folder that relative file names (an FE body's
    ``structure``) are taken from: the model file's folder, never the working
    directory of the process (default: the folder of ``source`` when it is a
    file, else the working directory).
    """
    _check_keys(data, _TOP_KEYS, "model")
    if base is None:
        base = Path(source).parent if source != "api" else Path(".")
    bodies = [_body(b, i, Path(base)) for i, b in enumerate(_table_list(data, "bodies"))]
    joints = [_joint(j, i) for i, j in enumerate(_table_list(data, "joints"))]
    drivers = [Driver(name=_req(d, "name", f"drivers[{i}]"), joint=_req(d, "joint", f"drivers[{i}]"),
                      coordinate=_whole(d.get("coordinate", 0), f"drivers[{i}].coordinate"), motion=str(_req(d, "motion", f"drivers[{i}]")))
               for i, d in enumerate(_table_list(data, "drivers"))]
    springs = [_spring(s, i) for i, s in enumerate(_table_list(data, "springs"))]
    forces = [_force(f, i) for i, f in enumerate(_table_list(data, "forces"))]
    sim = data.get("simulation", {})
    _check_keys(sim, _SIM_KEYS, "simulation")
    outputs = _table(data, "outputs")
    _check_keys(outputs, _OUTPUT_KEYS, "outputs")
    points = _names(outputs.get("points", []), "outputs.points", 'points = ["rod.M", "link2.T"]')
    inputs = [_input(u, i) for i, u in enumerate(_table_list(data, "inputs"))]
    return System(
        name=str(data.get("name", default_name)),
        bodies=tuple(bodies),
        joints=tuple(joints),
        gravity=data.get("gravity", (0.0, 0.0, 0.0)),
        drivers=tuple(drivers),
        springs=tuple(springs),
        forces=tuple(forces),
        parameters=tuple((str(k), _number(v, f"parameters.{k}")) for k, v in _table(data, "parameters").items()),
        initial=tuple((k, _number(v, f"initial.{k}")) for k, v in _table(data, "initial").items()),
        initial_speeds=tuple((k, _number(v, f"initial_speeds.{k}"))
                             for k, v in _table(data, "initial_speeds").items()),
        fixed_initial=tuple(data["fixed_initial"]) if "fixed_initial" in data else None,
        planar=_flag(data.get("planar"), "planar"),
        simulation=SimulationSettings(**{k: _simulation_value(k, v) for k, v in sim.items()}),
        study=_study(data["study"]) if "study" in data else None,
        output_points=tuple(points),
        inputs=tuple(inputs),
        output_coordinates=_names(outputs.get("coordinates", []), "outputs.coordinates",
                                  'coordinates = true, or coordinates = ["shoulder.rz"]', every=True),
        output_speeds=_names(outputs.get("speeds", []), "outputs.speeds",
                             'speeds = true, or speeds = ["shoulder.rz"]', every=True),
        output_reactions=_names(outputs.get("reactions", []), "outputs.reactions", 'reactions = ["pin"]'),
        output_modal=_names(outputs.get("modal", []), "outputs.modal", 'modal = true, or modal = ["link1"]',
                            every=True),
        source=source,
    )


# ----------------------------------------------------------------------------- items
def _body(b: dict, index: int, base: Path = Path(".")):
    item = f"bodies[{index}]"
    name = _req(b, "name", item)
    item = f"bodies.{name}"
    kind = str(b.get("type", "rigid")).lower()
    if kind not in _BODY_KEYS:
        raise ModelError(f"unknown body type {kind!r}", item=f"{item}.type",
                         fix="use one of: ground, rigid, beam, fe")
    _check_keys(b, _BODY_KEYS[kind], item)
    points = b.get("points", {})
    if not isinstance(points, dict):
        raise ModelError("points must be a table of name = position", item=f"{item}.points",
                         fix="write points = { A = [0, 0, 0] } (beams: points = { A = 0.0 })")
    if kind == "ground":
        return Ground(name=name, points=points)
    if kind == "rigid":
        return RigidBody(name=name, mass=_req(b, "mass", item), com=b.get("com", (0, 0, 0)),
                         inertia=b.get("inertia", (0, 0, 0)), points=points)
    if kind == "fe":
        return FEBody(name=name, structure=_structure_path(_req(b, "structure", item), base, f"{item}.structure"),
                      points=points, modes=_fe_modes(b.get("modes", {}), item))
    return FlexibleBeam(name=name, length=_req(b, "length", item), section=_section(b, item),
                        points=points, modes=_modes(b.get("modes", {}), item))


_PIECE_KEYS = {"from", "rhoA", "EI", "EIz", "EIy", "EA", "GJ", "rhoIp"}


def _section(b: dict, item: str) -> BeamSection | PiecewiseSection:
    """Section data: rhoA/EI(z,y)/EA/GJ/rhoIp (numbers, or expressions in x and L), E/G/rho with
    A/Iz/Iy/Ip, or ``sections``: a list of pieces, each with ``from`` and rhoA/EI/..."""
    if "sections" in b:
        clash = sorted(set(b) & (_PIECE_KEYS | {"E", "G", "rho", "A", "Iz", "Iy", "Ip"}))
        if clash:
            raise ModelError(f"'sections' and {clash[0]!r} both given", item=f"{item}.{clash[0]}",
                             fix="give the section either in pieces (sections = [...]) or once")
        pieces = b["sections"]
        if not isinstance(pieces, list) or not pieces or not all(isinstance(p, dict) for p in pieces):
            raise ModelError("sections must be a list of tables", item=f"{item}.sections",
                             fix="write sections = [{ from = 0.0, rhoA = 2.7, EI = 50.0 }, { from = 0.5, ... }]")
        out = []
        for k, piece in enumerate(pieces):
            it = f"{item}.sections[{k}]"
            _check_keys(piece, _PIECE_KEYS, it)
            out.append((_number(_req(piece, "from", it), f"{it}.from"), _direct_section(piece, it)))
        try:
            return PiecewiseSection(tuple(out))
        except ModelError as err:
            raise ModelError(err.message, item=f"{item}.sections", fix=err.fix) from None
    if "E" in b or "rho" in b:
        return _material_section(b, item)
    return _direct_section(b, item)


def _direct_section(b: dict, item: str) -> BeamSection:
    """rhoA, EI (EIz), EIy, EA, GJ, rhoIp: numbers or expressions in x and L."""
    def get(key):
        if key not in b:
            return None
        return b[key] if isinstance(b[key], str) else _number(b[key], f"{item}.{key}")

    ei = get("EIz") if "EIz" in b else get("EI")
    if ei is None:
        raise ModelError("beam needs its bending stiffness", item=f"{item}.EI", fix="give EI (or EIz), or E with Iz")
    sec = dict(rhoA=get("rhoA") if "rhoA" in b else _req(b, "rhoA", item), EIz=ei, EIy=get("EIy"), EA=get("EA"),
               GJ=get("GJ"), rhoIp=get("rhoIp"))
    return _checked_section(sec, b, item)


def _checked_section(sec: dict, b: dict, item: str) -> BeamSection:
    try:
        return BeamSection(**sec)
    except ModelError as err:
        bad = err.item.replace("section", item)
        if bad.endswith(".EIz") and "EIz" not in b and "EI" in b:
            bad = bad[:-1]
        raise ModelError(err.message, item=bad, fix=err.fix) from None


def _material_section(b: dict, item: str) -> BeamSection:
    """E, G, rho with A, Iz, Iy, Ip (numbers)."""
    def get(key):
        return None if key not in b else _number(b[key], f"{item}.{key}")

    E, rho, A = (_number(_req(b, k, item), f"{item}.{k}") for k in ("E", "rho", "A"))
    Iz = _number(_req(b, "Iz", item), f"{item}.Iz")
    Iy, Ip, G = get("Iy"), get("Ip"), get("G")
    sec = dict(rhoA=rho * A, EIz=E * Iz, EIy=None if Iy is None else E * Iy, EA=E * A,
               GJ=None if (G is None or Ip is None) else G * Ip, rhoIp=None if Ip is None else rho * Ip)
    return _checked_section(sec, b, item)


def _modes(m: dict, item: str) -> ModeRequest:
    item = f"{item}.modes"
    if not isinstance(m, dict):
        raise ModelError("modes must be a table", item=item, fix="write [bodies.modes] with e.g. bending_y = 3")
    _check_keys(m, _MODE_KEYS, item)
    counts = tuple((DeformationKind.parse(k, item=item), _whole(v, f"{item}.{k}")) for k, v in m.items()
                   if k not in _MODE_OPTIONS)
    functions = _ritz_functions(m.get("functions"), dict(counts), f"{item}.functions")
    overrides = []
    for point, per_kind in _table(m, "override", item).items():
        if isinstance(per_kind, str):  # shorthand: point = "free" sets bending in the x-y plane
            per_kind = {"bending_y": per_kind}
        if not isinstance(per_kind, dict):
            raise ModelError(f"expected a condition word or a table, got {per_kind!r}",
                             item=f"{item}.override.{point}", fix='write A = "free" or A = { bending_y = "free" }')
        for kind_word, bc in per_kind.items():
            overrides.append((point, DeformationKind.parse(kind_word, item=f"{item}.override.{point}"), str(bc)))
    fem = m.get("fem_elements")
    fem = None if fem is None else _whole(fem, f"{item}.fem_elements")
    try:
        return ModeRequest(counts=counts or ((DeformationKind.BENDING_Y, 1),), overrides=tuple(overrides),
                           fem_elements=fem,
                           damping_ratio=m.get("damping_ratio", 0.0), stiffening=bool(m.get("stiffening", False)),
                           method=ModeMethod.parse(m["method"], item=f"{item}.method") if "method" in m
                           else ModeMethod.EIGEN, static_points=_point_list(m.get("static_points"),
                                                                             f"{item}.static_points"),
                           functions=functions)
    except ModelError as err:  # ModeRequest names its items relative to "modes"; say which body's
        raise ModelError(err.message, item=err.item.replace("modes", item, 1), fix=err.fix) from None


def _ritz_functions(value, counts: dict, item: str) -> tuple:
    """``functions``: a list of expression texts (the ``bending_y`` functions) or a table kind -> list.

    A count given next to them must be their number (``ritz`` takes its counts from the functions).
    """
    if value is None:
        return ()
    table = {"bending_y": value} if isinstance(value, list) else value
    if not isinstance(table, dict):
        raise ModelError(f"expected a list of expressions in x or a table of them per kind, got {value!r}", item=item,
                         fix='write functions = ["x**2", "x**3"] or functions = { bending_y = ["x**2"], axial = ["x"] }')
    out = []
    for word, texts in table.items():
        kind = DeformationKind.parse(word, item=item)
        at = item if isinstance(value, list) else f"{item}.{word}"
        if not isinstance(texts, list) or not texts or not all(isinstance(t, str) for t in texts):
            raise ModelError(f"expected a non-empty list of expressions in x, got {texts!r}", item=at,
                             fix='write e.g. ["x**2", "x**3"] (strings)')
        if kind in counts and counts[kind] != len(texts):
            raise ModelError(f"{kind.value} = {counts[kind]} but {len(texts)} Ritz functions are given", item=at,
                             fix=f"leave {kind.value} out (the functions set the count) or give as many functions")
        out.append((kind, tuple(texts)))
    for kind, n in counts.items():
        if n and kind not in dict(out):
            raise ModelError(f"{kind.value} = {n} but no {kind.value} Ritz functions are given", item=item,
                             fix=f"give functions = {{ {kind.value} = [...] }} or leave {kind.value} out")
    return tuple(out)


def _structure_path(value, base: Path, item: str) -> str:
    """An FE body's structure file, relative to the model file's folder ``base`` (absolute paths stay)."""
    if not isinstance(value, str) or not value.strip():
        raise ModelError(f"expected a file name, got {value!r}", item=item,
                         fix='write structure = "part/structure.json" (relative to the model file)')
    if "\x00" in value:
        raise ModelError("the file name contains a NUL character", item=item, fix="write a plain file name")
    path = Path(value)  # taken literally: no ~ or $VAR expansion
    return str(path if path.is_absolute() else base / path)


def _fe_modes(m: dict, item: str) -> FEModes:
    item = f"{item}.modes"
    if not isinstance(m, dict):
        raise ModelError("modes must be a table", item=item, fix="write [bodies.modes] with e.g. count = 4")
    _check_keys(m, _FE_MODE_KEYS, item)
    method = ModeMethod.parse(m["method"], item=f"{item}.method") if "method" in m else ModeMethod.EIGEN
    overrides = _table(m, "override", item)
    static = _point_list(m.get("static_points"), f"{item}.static_points")
    try:
        return FEModes(count=None if "count" not in m else _whole(m["count"], f"{item}.count"), method=method,
                       damping_ratio=_number(m.get("damping_ratio", 0.0), f"{item}.damping_ratio"),
                       overrides=tuple(overrides.items()), static_points=static)
    except ModelError as err:  # FEModes names its items relative to "modes"; say which body's
        raise ModelError(err.message, item=err.item.replace("modes", item, 1), fix=err.fix) from None


def _point_list(value, item: str) -> tuple[str, ...] | None:
    """An optional list of point names."""
    if value is None:
        return None
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ModelError(f"expected a list of point names, got {value!r}", item=item, fix='write static_points = ["B"]')
    return tuple(value)


def _joint(j: dict, index: int) -> Joint:
    item = f"joints[{index}]"
    name = _req(j, "name", item)
    item = f"joints.{name}"
    _check_keys(j, _JOINT_KEYS, item)
    kind = JointKind.parse(_req(j, "kind", item), item=f"{item}.kind")
    parent, parent_point = _body_point(_req(j, "parent", item), f"{item}.parent")
    child, child_point = _body_point(_req(j, "child", item), f"{item}.child")
    extra = {k: j[k] for k in ("axis", "axis2", "child_axis", "child_axis2") if k in j}
    return Joint(name=name, kind=kind, parent=parent, parent_point=parent_point, child=child,
                 child_point=child_point, **extra)


def _spring(s: dict, index: int) -> SpringDamper:
    item = f"springs[{index}]"
    name = _req(s, "name", item)
    kw = dict(name=name, stiffness=s.get("stiffness", 0.0), damping=s.get("damping", 0.0),
              rest=_number(s.get("rest", 0.0), f"springs.{name}.rest"))
    if "joint" in s:
        kw.update(joint=s["joint"], coordinate=_whole(s.get("coordinate", 0), f"springs.{name}.coordinate"))
    else:
        a, pa = _body_point(_req(s, "a", f"springs.{name}"), f"springs.{name}.a")
        b, pb = _body_point(_req(s, "b", f"springs.{name}"), f"springs.{name}.b")
        kw.update(body_a=a, point_a=pa, body_b=b, point_b=pb)
    return SpringDamper(**kw)


def _force(f: dict, index: int) -> Force:
    item = f"forces[{index}]"
    name = _req(f, "name", item)
    if "joint" in f:   # a generalised force on a joint coordinate: value = expression
        if "at" in f or "components" in f:
            raise ModelError("a force on a joint has a value, not a point or components", item=f"forces.{name}",
                             fix="write joint, coordinate and value = F, or at and components")
        return Force(name=name, body=None, point=None, components=(str(_req(f, "value", f"forces.{name}")),),
                     joint=f["joint"], coordinate=_whole(f.get("coordinate", 0), f"forces.{name}.coordinate"))
    body, point = _body_point(_req(f, "at", f"forces.{name}"), f"forces.{name}.at")
    comps = f.get("components", (0, 0, 0))
    if not isinstance(comps, list) or len(comps) != 3:
        raise ModelError("a force needs three components", item=f"forces.{name}.components",
                         fix="write components = [Fx, Fy, Fz]")
    return Force(name=name, body=body, point=point, components=tuple(str(c) for c in comps))


def _input(u: dict, index: int) -> Input:
    """One ``[[inputs]]`` entry; ``kind`` defaults to ``joint`` with a ``joint`` key, ``force`` with ``at``."""
    name = _req(u, "name", f"inputs[{index}]")
    item = f"inputs.{name}"
    _check_keys(u, _INPUT_KEYS, item)
    kind = InputKind.parse(u["kind"], f"{item}.kind") if "kind" in u else (
        InputKind.FORCE if "at" in u else InputKind.JOINT)
    kw: dict[str, Any] = dict(name=name, kind=kind, start=u.get("start", ()), unit=u.get("unit", ""))
    if kind in (InputKind.FORCE, InputKind.TORQUE):
        if "joint" in u or "coordinate" in u:
            raise ModelError(f"a {kind.value} input acts at a body point", item=item,
                             fix='write at = "body.point" instead of joint and coordinate')
        kw["body"], kw["point"] = _body_point(_req(u, "at", item), f"{item}.at")
    else:
        if "at" in u:
            raise ModelError(f"a {kind.value} input acts on a joint coordinate", item=item,
                             fix="write joint = \"...\" and coordinate = 0 instead of at")
        kw["joint"] = _req(u, "joint", item)
        kw["coordinate"] = _whole(u.get("coordinate", 0), f"{item}.coordinate")
    start = kw["start"]
    if "start" in u and (not isinstance(start, (int, float, list)) or isinstance(start, bool)):
        raise ModelError(f"expected a number or a list of numbers, got {start!r}", item=f"{item}.start",
                         fix="write start = 0.0, or start = [0.0, 0.0, 0.0]")
    kw["start"] = tuple(start) if isinstance(start, list) else start
    return Input(**kw)


def _names(value, item: str, example: str, every: bool = False):
    """A list of names in ``[outputs]``; ``every``: ``true`` stands for all of them (``false``: none)."""
    if every and isinstance(value, bool):
        return True if value else ()
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ModelError(f"expected a list of names{' or true' if every else ''}, got {value!r}", item=item,
                         fix=f"write {example}")
    return tuple(value)


# ---------------------------------------------------------------------------- helpers
def _table_list(data: dict, key: str) -> list[dict]:
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ModelError(f"'{key}' must be an array of tables", item=key, fix=f"write each entry as [[{key}]]")
    return value


def _req(table: dict, key: str, item: str):
    if key not in table:
        raise ModelError(f"missing '{key}'", item=item, fix=f"add {key} = ...")
    if key == "name" and (not isinstance(table[key], str) or not table[key]):
        raise ModelError(f"a name must be a non-empty string, got {table[key]!r}", item=f"{item}.name",
                         fix='write name = "..."')
    return table[key]


def _table(data: dict, key: str, item: str = "") -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ModelError(f"'{key}' must be a table", item=f"{item}.{key}" if item else key,
                         fix=f"write [{key}] with name = value lines")
    return value


def _simulation_value(key: str, value):
    """One ``[simulation]`` entry, checked: ``n_out`` and ``max_steps`` whole, ``integrator`` a known name,
    the rest numbers."""
    item = f"simulation.{key}"
    if key == "n_out":
        return _whole(value, item)
    if key == "max_steps":
        steps = _whole(value, item)
        if steps < 1:
            raise ModelError(f"must be at least 1, got {steps}", item=item,
                             fix="give the step limit per output interval, e.g. max_steps = 100000")
        return steps
    if key == "integrator":
        if value not in INTEGRATORS:
            raise ModelError(f"unknown integrator {value!r}", item=item, fix=f"use one of: {', '.join(INTEGRATORS)}")
        return value
    return _number(value, item)


def _study(table) -> StudySettings:
    """The ``[study]`` table: every key checked by :func:`symflex.model.system.study_value`."""
    _check_keys(table, _STUDY_KEYS, "study")
    values = {k: study_value(k, v) for k, v in table.items() if k != "published"}
    if "published" in table:
        values["published"] = _published(table["published"])
    return StudySettings(**values)


def _published(table) -> PublishedTables:
    """``[study.published]``: label, threshold and tables A, B, C (V in 1e-4 m^2 s)."""
    item = "study.published"
    _check_keys(table, _PUBLISHED_KEYS, item)
    label = table.get("label", "published")
    if not isinstance(label, str) or not label.strip():
        raise ModelError(f"expected a non-empty string, got {label!r}", item=f"{item}.label",
                         fix='write label = "Author year"')
    tables = []
    for key in ("A", "B", "C"):
        if key in table:
            values = table[key]
            if not isinstance(values, list) or not values:
                raise ModelError("expected a list of numbers", item=f"{item}.{key}", fix=f"write {key} = [10.5, 10.6]")
            tables.append((key, tuple(_number(v, f"{item}.{key}") for v in values)))
    threshold = _number(table["threshold"], f"{item}.threshold") if "threshold" in table else None
    return PublishedTables(label=label.strip(), threshold=threshold, tables=tuple(tables))


def _flag(value, item: str) -> bool | None:
    """An optional true/false key (absent: ``None``)."""
    if value is None or isinstance(value, bool):
        return value
    raise ModelError(f"expected true or false, got {value!r}", item=item, fix=f"write {item} = true or false, or leave it out")


def _whole(value, item: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ModelError(f"expected a whole number, got {value!r}", item=item, fix="write a whole number, e.g. 3")
    return value


def _number(value, item: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelError(f"expected a number, got {value!r}", item=item, fix="write a number")
    return float(value)


def _check_keys(table: dict, allowed: set[str], item: str) -> None:
    if not isinstance(table, dict):
        raise ModelError("expected a table", item=item, fix="see docs/model_file.md")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ModelError(f"unknown key {unknown[0]!r}", item=item,
                         fix=f"use one of: {', '.join(sorted(allowed))}")


def _body_point(text: str, item: str) -> tuple[str, str]:
    if not isinstance(text, str) or text.count(".") != 1 or "" in text.split("."):
        raise ModelError(f"expected 'body.point', got {text!r}", item=item,
                         fix="name the body and its point, e.g. 'crank.B'")
    body, point = text.split(".")
    return body, point
