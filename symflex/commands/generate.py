"""``symflex generate MODEL.toml --out DIR``: C code of the equations of motion.

Writes to ``DIR``, all files or none (atomic):

* ``<name>.c``, ``<name>.h``: the CasADi-generated functions of
  :func:`symflex.numeric.model.model_functions` (``<name>_M``, ``<name>_h``,
  ``<name>_energy`` and, with constraints, ``<name>_g``, ``<name>_G``);
* ``<fn>.casadi``: each function serialised (``casadi.Function.load``);
* ``<name>_data.h``: the sizes (``NY``, ``NG``, ``NP``, ``NU``), the default
  parameter vector ``p``, the parameters' names and indices
  (``<NAME>_P_<PARAMETER>``), the coordinate names and the inputs' names,
  units and start values, for C programs calling the functions (every
  function takes the inputs ``u`` right after ``t``);
* a complete simulator in C (:func:`symflex.simulate.explicit.render_export`):
  ``<name>_sim.c/.h`` (the right-hand side ``<name>_ode`` of
  :mod:`symflex.simulate.explicit` and, with constraints, the projections
  ``<name>_proj_pos``, ``<name>_proj_vel``), ``<name>_simulate.c/.h`` (the
  Dormand-Prince integrator bound to them, ``<name>_simulate``) and the
  model-independent ``sfx_dopri5.c/.h``; the same code
  ``simulate(..., integrator="dopri5")`` runs (see ``examples/c_driver``).

With ``--fmu OUT.fmu`` (instead of or besides ``--out``) it writes an FMI 2.0
FMU for Model Exchange and Co-Simulation of the model (:mod:`symflex.fmu`;
docs/fmu.md), built here with gcc; the same model gives the same archive bytes.

The output depends only on the model file (and ``--modes``, ``--bake``), byte
for byte on one machine; ``--check`` compares with what is in ``DIR`` instead
of writing (exit 1 when anything differs), by the rule of
:func:`symflex.numeric.codegen.differing_files`: the text exactly, the floating
literals (which LAPACK kernels of other CPUs change in the last bits) to a
relative 1e-12. With ``--bake`` the numbers are inside the expressions, where
sympy orders and simplifies terms by their values (a factor 1 that comes out as
1.0000000000000002 stays), so the shape of baked code itself may differ between
CPUs: ``--check`` of baked code holds on the kind of machine that wrote it.
The C compiles with ``gcc -O2 -Wall`` and loads back with ``casadi.external``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import casadi

from symflex.build import Built, build
from symflex.commands.derive import add_force_argument
from symflex.eom import DeriveOptions
from symflex.model import load_model
from symflex.errors import SymflexError
from symflex.fmu import build_fmu, write_fmu
from symflex.atomic import write_files_atomically
from symflex.numeric.codegen import differing_files, render_c
from symflex.numeric.model import model_functions
from symflex.simulate.explicit import render_export


def register(subparsers) -> None:
    """Add the ``generate`` subcommand."""
    p = subparsers.add_parser("generate", help="write C code of the equations of motion",
                              description=__doc__.splitlines()[0])
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--out", metavar="DIR", help="output directory (created if missing)")
    p.add_argument("--fmu", metavar="OUT.fmu", help="write an FMI 2.0 FMU (Model Exchange and Co-Simulation)")
    p.add_argument("--bake", action="store_true", help="numbers instead of the parameter input p")
    p.add_argument("--modes", type=int, default=None, metavar="N",
                   help="modes per requested deformation kind of every beam (overrides the file)")
    p.add_argument("--check", action="store_true",
                   help="write nothing; exit 1 if DIR does not hold exactly what would be written")
    p.add_argument("--json", action="store_true", help="print a JSON document of what was written")
    add_force_argument(p)
    p.set_defaults(func=run)


def _c_name(name: str) -> str:
    """A parameter's name as the tail of a C macro: letters, digits and underscores, upper case."""
    return "".join(c if c.isalnum() else "_" for c in name).upper()


def data_header(prep: Built) -> bytes:
    """``<name>_data.h``: sizes, default parameters, their names and indices, coordinate and input names as C.

    The parameters are tunable by name: ``<NAME>_P_<PARAMETER>`` is the index
    of a parameter in ``p`` (``p[DOUBLE_PENDULUM_P_LINK2_M] = 1.2``), and
    ``<name>_parameter_names`` lists them in order.
    """
    cm = prep.model
    name = cm.name
    up = name.upper()
    p_names = list(cm.parameter_names) or [str(s) for s in prep.eom.p]
    lines = [f"/* Data of the generated model '{name}', written by symflex generate. */",
             f"#ifndef {up}_DATA_H", f"#define {up}_DATA_H", "",
             f"#define {up}_NY {cm.ny}", f"#define {up}_NG {cm.ng}", f"#define {up}_NP {cm.np}",
             f"#define {up}_NU {cm.nu}", "",
             "/* Default parameter values p, in the order of the input p. */",
             f"static const double {name}_p_default[{max(cm.np, 1)}] = {{"]
    values = list(cm.p_values) or [0.0]
    for i, v in enumerate(values):
        label = p_names[i] if i < len(p_names) else "(no parameters)"
        lines.append(f"  {'%.17g' % float(v):>24}, /* {label} */")  # %.17g round-trips a double
    lines += ["};", "", "/* Index of each parameter in p, by name. */"]
    macros: dict[str, int] = {}
    for i, n in enumerate(p_names):   # names that differ only in case or punctuation get their index appended
        macro = _c_name(n)
        macros[macro if macro not in macros else f"{macro}_{i}"] = i
    lines += [f"#define {up}_P_{m} {i}" for m, i in macros.items()]
    lines += ["", "/* Names of the parameters p, in order. */",
              f"static const char* const {name}_parameter_names[{max(cm.np, 1)}] = {{"]
    lines += [f"  {json.dumps(n)}," for n in p_names] or ["  \"\","]
    lines += ["};", "", "/* Names of the coordinates y (and speeds yd), in order. */",
              f"static const char* const {name}_coordinate_names[{cm.ny}] = {{"]
    lines += [f"  {json.dumps(n)}," for n in cm.coordinate_names]
    lines += ["};", "", "/* Inputs u: names, units and start values (held by symflex simulate), in order. */",
              f"static const char* const {name}_input_names[{max(cm.nu, 1)}] = {{"]
    lines += [f"  {json.dumps(n)}," for n in cm.input_names] or ["  \"\","]
    lines += ["};", f"static const char* const {name}_input_units[{max(cm.nu, 1)}] = {{"]
    units = list(cm.input_units) or [""] * cm.nu
    lines += [f"  {json.dumps(n)}," for n in units] or ["  \"\","]
    lines += ["};", f"static const double {name}_u_start[{max(cm.nu, 1)}] = {{"]
    lines += [f"  {'%.17g' % float(v):>24}," for v in cm.input_start] or ["  0.0,"]
    lines += ["};", "", f"#endif /* {up}_DATA_H */", ""]
    return "\n".join(lines).encode()


def render(prep: Built) -> dict[str, bytes]:
    """All files of the output directory, in memory."""
    functions: list[casadi.Function] = model_functions(prep.model)
    files = render_c(functions, prep.model.name)
    files[f"{prep.model.name}_data.h"] = data_header(prep)
    files.update(render_export(prep.model))
    return files


def run_fmu(args: argparse.Namespace, prep: Built) -> dict:
    """Build the FMU of ``prep`` and write it to ``args.fmu`` (all or nothing)."""
    start = time.perf_counter()
    data = build_fmu(prep)
    path = write_fmu(data, args.fmu)
    return {"fmu": str(path), "bytes": len(data), "fmu_s": time.perf_counter() - start}


def _check_targets(args: argparse.Namespace) -> None:
    """Refuse bad output paths before the derivation (which takes seconds)."""
    if args.out is None and args.fmu is None:
        raise SymflexError("nothing to write", source=args.model, item="--out/--fmu",
                           fix="give --out DIR (C code) and/or --fmu OUT.fmu")
    if args.fmu is not None:
        fmu = Path(args.fmu)
        if not fmu.parent.is_dir():
            raise SymflexError("the folder does not exist", source=str(fmu), item="--fmu",
                               fix=f"create {fmu.parent} first, or write the FMU into an existing folder")
        if args.check:
            raise SymflexError("--check compares C code only", source=args.model, item="--fmu",
                               fix="drop --fmu, or drop --check")


def run(args: argparse.Namespace) -> int:
    _check_targets(args)
    prep = build(load_model(args.model), modes=args.modes, options=DeriveOptions(bake=args.bake), force=args.force)
    if args.out is None:
        doc = {"model": prep.system.name, **run_fmu(args, prep)}
        print(json.dumps(doc, indent=2) if args.json else f"wrote {doc['fmu']}")
        return 0
    start = time.perf_counter()
    files = render(prep)
    render_s = time.perf_counter() - start
    out = Path(args.out)
    if args.check:
        differ = differing_files(files, out)
        for f in differ:
            print(f"differs: {out / f}", file=sys.stderr)
        return 1 if differ else 0
    if out.exists() and not out.is_dir():
        raise SymflexError("exists and is not a directory", source=str(out), item="--out",
                           fix="choose a directory")
    out.mkdir(parents=True, exist_ok=True)
    write_files_atomically({out / f: data for f, data in files.items()})
    fmu_doc = run_fmu(args, prep) if args.fmu is not None else {}
    doc = {"model": prep.system.name, "out": str(out), "files": sorted(files),
           "functions": [f.name() for f in model_functions(prep.model)],
           "derive_s": prep.seconds["bodies"] + prep.seconds["derive"], "convert_s": prep.seconds["convert"],
           "render_s": render_s, **fmu_doc}
    print(json.dumps(doc, indent=2) if args.json else
          "\n".join([f"wrote {out / f}" for f in sorted(files)] + ([f"wrote {fmu_doc['fmu']}"] if fmu_doc else [])))
    return 0
