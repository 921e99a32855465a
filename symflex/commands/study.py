"""``symflex study MODEL.toml|slider-crank|double-pendulum|all``: which mode sets, and how many modes?

Compares the mode sets (boundary conditions) of a model's flexible bodies
against a converged reference and ranks them by the modes each needs for the
threshold. The settings come from the model file's ``[study]`` table, each
overridden by its flag; ``slider-crank`` and ``double-pendulum`` are
Heckmann's (2010) studies, two packaged model files with a ``[study]`` table
(``all``: both). Every run is cached in ``OUT/cache`` (an interrupted study
resumes; a changed model gives its runs new keys). Writes ``OUT/report.md``,
``OUT/<study>.json``, ``OUT/<study>.csv`` and PNG plots. ``--json`` prints
``[{"study", "body", "tables": {"A": {"n", "V"}, ...}, "modes_needed",
"ranking", "recommendation", "reference", ...}]`` instead of the summary.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

from symflex.errors import ModelError, StudyError
from symflex.model import StudySettings, System, load_model
from symflex.model.system import study_value
from symflex.studies.comparison import forked_map, run_studies, study_specs
from symflex.studies.heckmann2010 import STUDIES, model_path
from symflex.studies.plan import studies_of
from symflex.studies.plots import write_plots
from symflex.studies.report import UNIT, summary, write_outputs
from symflex.studies.runner import Backend, RunCache, dask_address

#: Exit status after Ctrl-C: 128 + SIGINT, what the shell reports for a program the signal ends.
EXIT_INTERRUPTED = 130

#: Flags that override a ``[study]`` key: (flag, key).
_OVERRIDES = (("body", "body"), ("bcs", "sets"), ("other", "other"), ("modes", "modes"), ("t_end", "t_end"),
              ("n_out", "n_out"), ("threshold", "threshold"), ("reference", "reference"), ("frame", "frame"),
              ("probe", "probe"))


def register(subparsers) -> None:
    """Add the ``study`` subcommand."""
    p = subparsers.add_parser("study", help="compare the mode sets of a model's flexible bodies (which boundary "
                                            "conditions, how many modes)", description=__doc__.splitlines()[0])
    p.add_argument("model", metavar="MODEL", help="a model file, or slider-crank, double-pendulum, all")
    p.add_argument("--body", help="flexible bodies to study, NAME[,NAME] (default: every one in turn)")
    p.add_argument("--bcs", help="mode sets to compare, SET[,SET...] like pinned-free, or for an FE body "
                                 "A:held,B:free (a repeated point starts the next set; default: every "
                                 "admissible set, the rule's first)")
    p.add_argument("--other", help="the set of tables A, B, C (default: free-free, or clamped-free where the "
                                   "rule gives free-free)")
    p.add_argument("--modes", help="mode counts, a range 1-N (default 1-7)")
    p.add_argument("--t-end", dest="t_end", type=float, help="simulated time in s (default: [simulation] t_end)")
    p.add_argument("--n-out", dest="n_out", type=int, help="output times per run (default: [simulation] n_out)")
    p.add_argument("--threshold", type=float, help="relative error that is accurate enough (default 0.05: 5 %%)")
    p.add_argument("--reference", help="mode counts of the reference and its check, A,B (default 12,16)")
    p.add_argument("--frame", help="common frame: chord, pinned-mean, tangent, mean (default: from the body's role)")
    p.add_argument("--probe", help="point whose deflection is plotted: a fraction of the length or a point name")
    p.add_argument("--no-stiffening", action="store_true", help="skip the runs with geometric stiffening")
    p.add_argument("--no-static", action="store_true",
                   help="do not rank the rule's set plus static modes at the loaded points (RULE+static), "
                        "nor, for an FE body, the rule's set as Craig-Bampton (RULE+craig-bampton)")
    p.add_argument("--out", default="study_out", help="output folder (default study_out/)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: the number of cores)")
    p.add_argument("--backend", default=None, choices=("processes", "serial", "dask"),
                   help="where runs execute (default processes; dask: a local Dask cluster, or the scheduler "
                        "of --scheduler / DASK_SCHEDULER_ADDRESS; needs the 'dask' extra)")
    p.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786 "
                                       "(implies --backend dask)")
    p.add_argument("--json", action="store_true", help="print the JSON documents")
    p.set_defaults(func=run)


def parse_modes(text: str) -> tuple[int, ...]:
    """``"1-7"`` -> (1, ..., 7); ``"3"`` -> (1, 2, 3)."""
    return _value("modes", text, "--modes")


def _value(key: str, value, flag: str, source: str = "api"):
    """A flag's value, checked as its ``[study]`` key would be, the error naming the flag."""
    try:
        return study_value(key, value, item=flag)
    except ModelError as err:
        raise StudyError(err.message, source=source, item=flag, fix=err.fix) from None


def _flag_value(key: str, text, flag: str, source: str):
    """Parse one override flag's text into the ``[study]`` key's type."""
    if key == "sets":
        return _value(key, split_sets(text) or [text], flag, source)
    if key == "body":
        return _value(key, [w for w in text.split(",") if w.strip()] or [text], flag, source)
    if key == "reference":
        try:
            counts = [int(w) for w in text.split(",")]
        except ValueError:
            counts = text
        return _value(key, counts, flag, source)
    if key == "probe":
        try:
            return _value(key, float(text), flag, source)
        except ValueError:
            return _value(key, text, flag, source)
    return _value(key, text, flag, source)


def split_sets(text: str) -> list[str]:
    """``"pinned-free,free-free"`` -> two beam sets; ``"A:held,B:free,A:free,B:free"`` -> two FE sets.

    An FE set's parts ``POINT:CONDITION`` are joined by commas too: a part joins the set before it
    unless that set names its point already (a point repeated starts the next set) or is a beam set.
    """
    groups: list[list[str]] = []
    for part in (w.strip() for w in text.split(",")):
        if not part:
            continue
        point = part.split(":", 1)[0] if ":" in part else None
        last = groups[-1] if groups else None
        if (point is not None and last is not None and all(":" in w for w in last)
                and point not in {w.split(":", 1)[0] for w in last} and not last[-1].lower().endswith("+static")):
            last.append(part)
        else:
            groups.append([part])
    return [",".join(g) for g in groups]


def overrides(args: argparse.Namespace) -> tuple[dict, dict]:
    """The ``[study]`` values given on the command line, and the flag naming each (for error messages)."""
    values, items = {}, {}
    for attr, key in _OVERRIDES:
        text = getattr(args, attr)
        if text is None:
            continue
        flag = "--" + attr.replace("_", "-")
        values[key] = _flag_value(key, text, flag, args.model)
        items[key] = flag
    if args.no_stiffening:
        values["stiffening"] = False
        items["stiffening"] = "--no-stiffening"
    if args.no_static:
        values["static"] = False
        items["static"] = "--no-static"
    return values, items


def models(target: str) -> list[System]:
    """The model files a target names: a path, a study of Heckmann (2010), or ``all`` (both)."""
    path = Path(target)
    if path.exists() or target.endswith(".toml") or os.sep in target:
        return [load_model(path)]
    if target == "all":
        return [load_model(model_path(name)) for name in STUDIES]
    if target in STUDIES:
        return [load_model(model_path(target))]
    raise StudyError(f"no model file {target!r} and no study of that name", item="MODEL",
                     fix="give a model file, or one of: " + ", ".join(STUDIES) + ", all")


def output_folder(out: Path) -> Path:
    """Create ``out`` and ``out/cache`` before any run, or refuse them (an existing file stays untouched).

    Raises
    ------
    StudyError
        If ``out`` or ``out/cache`` is an existing file, or the folders cannot be created.
    """
    for folder in (out, out / "cache"):
        if folder.exists() and not folder.is_dir():
            raise StudyError("exists and is not a directory", source=str(folder), item="--out",
                             fix="give a folder (new or existing) for the study's outputs, e.g. --out study_out")
    try:
        (out / "cache").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StudyError(f"cannot create the output folder ({exc.strerror})", source=str(out), item="--out",
                         fix="give a folder you can write (no part of the path may be a file)") from None
    return out


def _backend(args: argparse.Namespace) -> tuple[Backend, str | None]:
    """The backend (``--scheduler`` implies Dask) and the scheduler address given, if any."""
    if args.scheduler is not None and args.backend not in (None, "dask"):
        raise StudyError(f"--scheduler submits to Dask, not to the {args.backend} backend", source=args.model,
                         item="--scheduler",
                         fix="drop --backend, or use --backend dask")
    backend = Backend(args.backend or ("dask" if args.scheduler else "processes"))
    return backend, args.scheduler


def run(args: argparse.Namespace) -> int:
    """Plan every study (all checks before the output folder is made), run, evaluate, report."""
    values, items = overrides(args)
    studies = []
    for system in models(args.model):
        settings = dataclasses.replace(system.study or StudySettings(), **values)
        studies += studies_of(system, settings, items=items)
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if jobs < 1:
        raise StudyError(f"--jobs {jobs} must be at least 1", source=args.model, item="--jobs",
                         fix="give --jobs 1 or more")
    backend, scheduler = _backend(args)
    out = output_folder(Path(args.out))
    try:
        return _run_and_report(args, studies, out, jobs, backend, scheduler)
    except KeyboardInterrupt:
        # every finished run is a whole cache entry (written by a temporary name): say so, resume later
        cache = RunCache(out / "cache")
        keys = {s.key() for st in studies for s in study_specs(st)}
        done = sum(cache.path(k).exists() for k in keys)
        print(f"symflex: study interrupted: {done} of {len(keys)} runs are in {out / 'cache'} "
              "(fix: run the same command again to compute only the rest)", file=sys.stderr)
        return EXIT_INTERRUPTED


def _run_and_report(args, studies, out: Path, jobs: int, backend: Backend, scheduler: str | None) -> int:
    """Run (or resume) the studies' runs in one pool, then write the plots, JSON, CSV and report."""
    t0 = time.perf_counter()
    results = run_studies(studies, out / "cache", jobs=jobs, backend=backend, scheduler=scheduler)
    # the studies' plots side by side, as their evaluations (matplotlib's import and drawing: seconds each)
    parallel = jobs if backend is Backend.PROCESSES else 1
    plots = dict(zip((st.name for st in studies),
                     forked_map(write_plots, [(st, res, out) for st, res in zip(studies, results)], parallel)))
    elapsed = time.perf_counter() - t0
    where = backend.value + (f" at {dask_address(scheduler)}" if backend is Backend.DASK and dask_address(scheduler)
                             else "")
    note = (f"Generated by `symflex study {' '.join(sys.argv[2:]) if sys.argv[1:2] == ['study'] else args.model}` "
            f"({where}, {jobs} jobs) in {elapsed:.1f} s (including runs taken from the cache, see each study's run "
            "line). V is Heckmann's (2010) int int ||r_a - r_b|| dx dt of the absolute material-point positions; "
            "see docs/studies.md.")
    report = write_outputs(out, list(zip(studies, results)), plots, note)
    if args.json:
        print(json.dumps([summary(r, st) for st, r in zip(studies, results)], indent=1))
    else:
        for st, r in zip(studies, results):
            _print_study(st, r)
        print(f"report: {report} ({elapsed:.1f} s)")
    return 0


def _print_study(study, result: dict) -> None:
    """The answer, the ranked table and tables A, B, C of one study, as plain text."""
    for key in ("linear", "stiffened"):
        if key not in result:
            continue
        ev = result[key]
        word = "with" if key == "stiffened" else "without"
        print(f"{study.name} ({study.body}, {word} stiffening): {ev['recommendation']}")
        ns = ev["ranking"][0]["n"]
        width = max(len(r["set"]) for r in ev["ranking"]) + 7
        print(f"  {'set':<{width}} {'modes':>6} " + " ".join(f"{'n=' + str(n):>7}" for n in ns)
              + "  omega1[rad/s]  s/run   (error against the reference, %)")
        for r in ev["ranking"]:
            name = r["set"] + (" (rule)" if r["rule"] else "")
            need = (str(r["modes_needed"]) + ("*" if r.get("above_again") else "")) if r["modes_needed"] \
                else f">{ns[-1]}"
            print(f"  {name:<{width}} {need:>6} " + " ".join(f"{_pct(v):>7}" for v in r["rel"])
                  + f"  {r['omega1']:13.4g}  {r['seconds_per_run']:5.2g}")
        for st in study.static_sets:
            if st.method == "craig-bampton":
                print(f"  {st.name}: n - {st.n_static} fixed-interface modes + {st.n_static} constraint modes at "
                      f"{', '.join(st.points)} (n counts every coordinate)")
                continue
            print(f"  {st.name}: n - {st.n_static} eigenmodes + {st.n_static} static mode"
                  f"{'' if st.n_static == 1 else 's'} at {', '.join(st.points)} (n counts every coordinate)")
        if any(r.get("above_again") for r in ev["ranking"]):
            print("  * above the threshold again at a larger count: does not converge to the reference")
        for tab, d in ev["tables"].items():
            print(f"  {tab} ({study.other_bc} vs {study.rule_bc}), V [1e-4 m^2 s]: "
                  + " ".join(f"{v / UNIT:.3g}" if v == v else "-" for v in d["V"]))


def _pct(v) -> str:
    return "-" if v is None or v != v else f"{100 * v:.3g}"
