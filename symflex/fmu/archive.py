r"""The FMU's files, its binary and the archive, byte for byte reproducible.

Model Exchange hands the host the index-1 form of the equations of motion
with Baumgarte's stabilisation over the full state :math:`x = (y, \dot y)`,

.. math::

    \begin{bmatrix} M & G^T \\ G & 0 \end{bmatrix}
    \begin{bmatrix} \ddot y \\ -\lambda \end{bmatrix} =
    \begin{bmatrix} h \\ -\gamma - 2\alpha\,\dot g - \beta^2 g \end{bmatrix},

the right-hand side of ``symflex simulate --integrator dopri5``
(:func:`symflex.simulate.explicit.explicit_functions`). It is a smooth
(analytic) function of :math:`x` wherever :math:`G` has full rank, with no
iteration inside: what a host's implicit solver (CVode's Newton iterations
and difference-quotient Jacobian) needs. Independent coordinates would need a
Newton solve for the dependent ones inside every evaluation, whose stopping
test makes the right-hand side only piecewise smooth, and a change of the
partition where the chosen coordinates stop being independent. The price of
the full state is drift off :math:`g = 0` of the order of the host's
tolerance, which the Baumgarte terms damp (:math:`\alpha = \beta = 10` 1/s,
symflex's default). Co-Simulation integrates the same equations with the
generated Dormand-Prince integrator and projects every accepted step and
every communication point onto the constraints.

Determinism: the zip entries are sorted, dated 1980-01-01 and stored with
fixed permissions; gcc runs in a fresh directory on relative file names with
``-ffile-prefix-map`` and the symbol table stripped (``-s``), so the binary
holds no path of the build.
"""

from __future__ import annotations

import hashlib
import io
import os
import platform
import shutil
import struct
import subprocess
import tempfile
import zipfile
from importlib import resources
from pathlib import Path

import casadi
import numpy as np

from symflex import __version__
from symflex.atomic import atomic_open
from symflex.build import Built
from symflex.errors import SymflexError
from symflex.fmu.description import Structure, model_description
from symflex.fmu.variables import Variable, fmu_variables, output_expressions, reaction_outputs
from symflex.numeric.codegen import render_c
from symflex.numeric.model import CasadiModel, validate_model
from symflex.simulate.explicit import bound_name, explicit_functions, integrator_source
from symflex.simulate.from_system import initial_conditions
from symflex.simulate.initial import consistent_initial_values
from symflex.simulate.inputs import held_model

__all__ = ["BAUMGARTE", "PROJ_TOL", "binary_path", "build_fmu", "fmu_sources", "write_fmu", "compile_binary"]

#: Baumgarte rates (alpha, beta) in 1/s of the index-1 form: symflex's default.
BAUMGARTE = (10.0, 10.0)
#: Newton on g = 0 (Co-Simulation steps, initialization) until max|g| <= PROJ_TOL: symflex's default.
PROJ_TOL = 1e-12
#: Attempted integrator steps per communication step.
MAX_STEPS = 10**7
#: gcc flags of the binary; -s drops the symbol table (file names), the exported fmi2 functions stay.
CFLAGS = ("-O2", "-Wall", "-fPIC", "-shared", "-fvisibility=hidden", "-DCASADI_SYMBOL_EXPORT=", "-s")
#: Fixed time stamp of every zip entry (the earliest a zip can hold).
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def _c_files() -> dict[str, bytes]:
    folder = resources.files("symflex.fmu") / "c"
    return {name: (folder / name).read_bytes() for name in ("sfx_fmi2.h", "sfx_fmu.c")}


def _args_macro(name: str, params: str) -> str:
    """``#define SFX_FMU_ARGS_<name>(params) {params}``: the argument list of a generated function.

    Every generated function takes the (held) inputs right after ``t``:
    ``(..., t, u, p)``; this is the one place the wrapper's calls get their order.
    """
    return f"#define SFX_FMU_ARGS_{name}({params}) {{{params}}}"


def _c_double(v: float) -> str:
    return "%.17g" % float(v)


def _c_array(ctype: str, name: str, values, n: int) -> str:
    """A static C array of at least one entry (C has no empty arrays)."""
    items = ", ".join(values) or "0"
    return f"static const {ctype} {name}[{max(n, 1)}] = {{{items}}};"


def _model_header(model: CasadiModel, held: CasadiModel, system, fns: dict[str, casadi.Function],
                  funcs_header: str, x0: np.ndarray, variables: list[Variable], guid: str, rtol: float) -> bytes:
    """``sfx_fmu_model.h``: sizes, start values, the functions and their argument lists for ``sfx_fmu.c``."""
    prefix = f"{model.name}_"
    wrappers: list[str] = []
    ode = bound_name(fns["ode"], wrappers)
    closed = model.ng > 0
    proj_pos = bound_name(fns["proj_pos"], wrappers) if closed else "NULL"
    proj_vel = bound_name(fns["proj_vel"], wrappers) if closed else "NULL"
    all_fns = list(fns.values())
    params = [v for v in variables if v.causality == "parameter"]
    reactions = reaction_outputs(held, system)
    n_out = sum(1 for v in variables if v.causality == "output") - 2 * model.ny - len(reactions)
    nu = model.nu
    R = np.asarray(model.input_rates, float).reshape(nu, nu)
    lines = [f"/* The model '{model.name}' for sfx_fmu.c; generated by symflex generate --fmu, do not edit. */",
             "#ifndef SFX_FMU_MODEL_H", "#define SFX_FMU_MODEL_H", f'#include "{funcs_header}"', "",
             f'#define SFX_FMU_NAME "{model.name}"', f'#define SFX_FMU_GUID "{guid}"',
             f"#define SFX_FMU_NY {model.ny}", f"#define SFX_FMU_NG {model.ng}", f"#define SFX_FMU_NP {model.np}",
             f"#define SFX_FMU_NU {nu}", f"#define SFX_FMU_NW {held.nu}  /* held inputs w = (u_k, t_k), or none */",
             f"#define SFX_FMU_NOUT {n_out}", f"#define SFX_FMU_NREACTION {len(reactions)}",
             f"#define SFX_FMU_SZ_ARG {max(f.sz_arg() for f in all_fns)}",
             f"#define SFX_FMU_SZ_RES {max(f.sz_res() for f in all_fns)}",
             f"#define SFX_FMU_SZ_W {max(f.sz_w() for f in all_fns)}",
             f"#define SFX_FMU_SZ_IW {max(f.sz_iw() for f in all_fns)}",
             f"#define SFX_FMU_ALPHA {_c_double(BAUMGARTE[0])}", f"#define SFX_FMU_BETA {_c_double(BAUMGARTE[1])}",
             f"#define SFX_FMU_PROJ_TOL {_c_double(PROJ_TOL)}", f"#define SFX_FMU_MAX_STEPS {MAX_STEPS}L",
             f"#define SFX_FMU_RTOL {_c_double(rtol)}  /* without a tolerance from fmi2SetupExperiment */", "",
             "/* The generated functions; the integrator calls ODE and the projections. */",
             f"#define SFX_FMU_ODE {ode}", f"#define SFX_FMU_PROJ_POS {proj_pos}",
             f"#define SFX_FMU_PROJ_VEL {proj_vel}", f"#define SFX_FMU_OUT {prefix}fmu_out", "",
             "/* Argument lists: the model inputs u go right after t in every function that takes them. */",
             _args_macro("ODE", "x, t, u, p, ab"), _args_macro("PROJ_POS", "y, t, u, p"),
             _args_macro("PROJ_VEL", "y, yd, t, u, p"), _args_macro("OUT", "y, yd, t, u, p"), "",
             "/* Start state x = (y, yd): symflex's consistent initial values at t = 0. */",
             f"static const double sfx_fmu_x_start[{2 * model.ny}] = {{{', '.join(map(_c_double, x0))}}};", "",
             "/* Default parameters p, and which of them a running simulation may change. */",
             f"static const double sfx_fmu_p_start[{max(model.np, 1)}] = "
             f"{{{', '.join(_c_double(v.start) for v in params) or '0'}}};",
             f"static const unsigned char sfx_fmu_p_tunable[{max(model.np, 1)}] = "
             f"{{{', '.join('1' if v.variability == 'tunable' else '0' for v in params) or '0'}}};",
             "",
             "/* Inputs: start values and rates R (row-major, du/dt = R u: a motion input's position moves with",
             " * its speed, the speed with its acceleration); reactions: the rows of lam they are. */",
             _c_array("double", "sfx_fmu_u_start", [_c_double(v) for v in model.input_start], nu),
             _c_array("double", "sfx_fmu_input_rates", [_c_double(v) for v in R.reshape(-1)], nu * nu),
             _c_array("int", "sfx_fmu_reaction_rows", [str(r) for *_, r in reactions], len(reactions)),
             *wrappers, "", "#endif", ""]
    return "\n".join(lines).encode()


def _dependencies(expr: casadi.SX, knowns: casadi.SX, vrs: list[int], clock: casadi.SX) -> tuple[int, ...] | None:
    """The value references of the knowns ``expr`` structurally depends on; ``None`` when it reads the
    time (``clock``: ``t`` and the hold time of the inputs)."""
    if casadi.depends_on(expr, clock):
        return None
    if knowns.numel() == 0:
        return ()
    sp = casadi.jacobian_sparsity(expr, knowns)
    return tuple(sorted({vrs[c] for c in sp.get_col()}))


def _structure(model: CasadiModel, held: CasadiModel, system, ode: casadi.Function,
               variables: list[Variable]) -> Structure:
    """ModelStructure: outputs and derivatives against the knowns, the states ``x = (y, yd)`` and the
    inputs ``u``, from the held model (its ``u`` is ``w = (u_k, t_k)``, see :func:`fmu_sources`)."""
    ny, nu = model.ny, model.nu
    w = held.u
    knowns = casadi.vertcat(held.y, held.yd, w[:nu])
    clock = casadi.vertcat(held.t, w[nu:])
    vrs = list(range(2 * ny)) + [v.vr for v in variables if v.causality == "input"]
    xdot, lam = ode(casadi.vertcat(held.y, held.yd), held.t, w, held.p, casadi.SX.sym("ab", 2))
    outputs: dict[int, tuple[int, ...] | None] = {i: (i,) for i in range(2 * ny)}
    exprs = [e for *_, e in output_expressions(held, system)] + [lam[r] for *_, r in reaction_outputs(held, system)]
    for k, expr in enumerate(exprs):
        outputs[3 * ny + k] = _dependencies(expr, knowns, vrs, clock)
    derivatives: dict[int, tuple[int, ...] | None] = {ny + i: (ny + i,) for i in range(ny)}
    for i in range(ny):
        derivatives[2 * ny + i] = _dependencies(xdot[ny + i], knowns, vrs, clock)
    return Structure(outputs=outputs, derivatives=derivatives)


def _guid(parts: dict[str, bytes]) -> str:
    """A GUID from the SHA-256 of the FMU's content: the same model gives the same GUID."""
    h = hashlib.sha256(b"".join(k.encode() + b"\0" + v + b"\0" for k, v in sorted(parts.items()))).hexdigest()
    return "{" + f"{h[0:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}" + "}"


def start_state(built: Built, held: CasadiModel) -> np.ndarray:
    """:math:`(y_0, \\dot y_0)` at ``t = 0``: the consistent initial values ``symflex simulate`` starts from
    (the inputs at their start values)."""
    kw = initial_conditions(built.system, held)
    iv = consistent_initial_values(held, kw["y0"], kw["yd0"], fixed=kw["fixed"], fixed_speeds=kw["fixed_speeds"],
                                   t0=0.0, p_values=held.p_values, u=held.input_start, angles=kw["angles"],
                                   accelerations=False)
    return np.concatenate([np.asarray(iv.y, float).reshape(-1), np.asarray(iv.yd, float).reshape(-1)])


def fmu_sources(built: Built) -> dict[str, bytes]:
    """Every file of the archive but the binary: ``{path in the archive: content}``.

    Raises
    ------
    ModelError
        Two variables would have the same name (a parameter called like an output).
    """
    model = validate_model(built.model)
    # The held form (symflex.simulate.inputs): its input is w = (u_k, t_k), the host's last setting and its
    # time, so a motion input moves with its speed and acceleration between settings; w = u without inputs.
    held = held_model(model)
    system = built.system
    name = model.name
    prefix = f"{name}_"
    explicit = explicit_functions(held, prefix)
    y, yd, t, w, p = held.y, held.yd, held.t, held.u, held.p
    outs = [expr for _, _, _, expr in output_expressions(held, system)]
    fmu_out = casadi.Function(f"{prefix}fmu_out", [y, yd, t, w, p], [casadi.densify(casadi.vertcat(*outs))],
                              ["y", "yd", "t", "u", "p"], ["out"])
    fns = {f.name()[len(prefix):]: f for f in [*explicit, fmu_out]}
    stem = f"{name}_fmu_funcs"
    generated = {k: v for k, v in render_c(list(fns.values()), name=stem).items() if k.endswith((".c", ".h"))}
    x0 = start_state(built, held)
    variables = fmu_variables(model, system, x0, list(model.parameter_names) or [str(s) for s in built.eom.p])
    seen: dict[str, int] = {}
    for v in variables:
        if v.name in seen:
            raise SymflexError(f"two FMU variables are called {v.name!r}", source=system.source or "api",
                               item=v.name, fix="rename the parameter or point")
        seen[v.name] = v.vr
    sim = system.simulation
    xml_args = dict(model_name=system.name, identifier=name,
                    description=f"symflex model {system.name}: {model.ny} coordinates, {model.ng} constraints",
                    version=__version__, variables=variables,
                    structure=_structure(model, held, system, fns["ode"], variables),
                    t_end=sim.t_end, tolerance=sim.reltol, step=sim.t_end / max(sim.n_out - 1, 1))
    sources = {**generated, **integrator_source(), **_c_files()}
    # The GUID is a hash of everything but itself.
    provisional = {"modelDescription.xml": model_description(guid="", **xml_args).encode(),
                   **{f"sources/{k}": v for k, v in sources.items()},
                   "x0": x0.tobytes()}
    guid = _guid(provisional)
    sources["sfx_fmu_model.h"] = _model_header(model, held, system, fns, f"{stem}.h", x0, variables, guid,
                                               sim.reltol)
    sources[f"{name}_fmu.c"] = "".join(f'#include "{f}"\n' for f in (f"{stem}.c", "sfx_dopri5.c", "sfx_fmu.c")).encode()
    files = {"modelDescription.xml": model_description(guid=guid, **xml_args).encode()}
    files.update({f"sources/{k}": v for k, v in sorted(sources.items())})
    return files


def compile_binary(files: dict[str, bytes], identifier: str, compiler: str = "gcc", source: str = "api") -> bytes:
    """Build ``<identifier>.so`` from the archive's ``sources/`` in a fresh directory; return its bytes.

    gcc compiles the one translation unit ``<identifier>_fmu.c`` (which includes the
    generated functions, the integrator and the wrapper) on relative names in
    the build directory, which ``-ffile-prefix-map`` maps to ``.``.

    Raises
    ------
    SymflexError
        No compiler, or the compilation failed (its first error line).
    """
    if shutil.which(compiler) is None:
        raise SymflexError(f"C compiler '{compiler}' not found", source=source, item="--fmu", fix="install gcc")
    with tempfile.TemporaryDirectory(prefix="sfx-fmu-") as tmp:
        build = Path(tmp)
        for k, v in files.items():
            if k.startswith("sources/"):
                (build / k[len("sources/"):]).write_bytes(v)
        cmd = [compiler, *CFLAGS, f"-ffile-prefix-map={build}=.", f"{identifier}_fmu.c", "-o", f"{identifier}.so",
               "-lm"]
        proc = subprocess.run(cmd, cwd=build, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            first = next((line for line in proc.stderr.splitlines() if "error" in line), proc.stderr.strip()[:200])
            raise SymflexError(f"C compilation of the FMU failed: {first}", source=source, item="--fmu",
                               fix="check the C compiler; report this if it persists")
        return (build / f"{identifier}.so").read_bytes()


def _zip(files: dict[str, bytes]) -> bytes:
    """A zip of ``files`` in sorted order with fixed dates and permissions (deflated)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name in sorted(files):
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # unix, so external_attr is read as permissions
            info.external_attr = 0o644 << 16
            zf.writestr(info, files[name], compresslevel=9)
    return buf.getvalue()


def binary_path(identifier: str, source: str = "api") -> str:
    """Where FMI 2.0 puts the binary of this platform: ``binaries/linux64/<id>.so``.

    Raises
    ------
    SymflexError
        On any other platform: only the 64-bit Linux build (gcc) is made and tested here.
    """
    system = platform.system()
    if system == "Linux" and struct.calcsize("P") == 8:
        return f"binaries/linux64/{identifier}.so"
    raise SymflexError(f"FMU binaries are built on 64-bit Linux only, not on {system} "
                       f"({struct.calcsize('P') * 8}-bit)", source=source, item="--fmu",
                       fix="generate the FMU on 64-bit Linux; its sources/ compile elsewhere with any C99 compiler")


def build_fmu(built: Built, compiler: str = "gcc") -> bytes:
    """The FMU archive of ``built`` (the model's chain, :func:`symflex.build.build`) as bytes."""
    source = built.system.source or "api"
    files = fmu_sources(built)
    name = validate_model(built.model).name
    files[binary_path(name, source)] = compile_binary(files, name, compiler, source)
    return _zip(files)


def write_fmu(data: bytes, path: str | os.PathLike) -> Path:
    """Write the archive to ``path`` atomically: all of it, or nothing (an existing file stays).

    Raises
    ------
    SymflexError
        The folder of ``path`` does not exist, or ``path`` is a folder.
    """
    out = Path(path)
    if not out.parent.is_dir():
        raise SymflexError("the folder does not exist", source=str(out), item="--fmu",
                           fix=f"create {out.parent} first, or write the FMU into an existing folder")
    if out.is_dir():
        raise SymflexError("is a folder", source=str(out), item="--fmu", fix="give a file name such as model.fmu")
    with atomic_open(out, "wb") as fh:
        fh.write(data)
    return out
