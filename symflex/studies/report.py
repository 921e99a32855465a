"""Results of comparison studies as JSON, CSV and a Markdown report.

Every file is written to a temporary name and renamed into place.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from symflex.atomic import write_text

UNIT = 1e-4  # Heckmann's (2010) tables are in 1e-4 m^2 s


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, creating its folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, text)


def _finite(obj):
    """NaN (a failed run) -> None, so the JSON is strict."""
    if isinstance(obj, float):
        return obj if obj == obj else None
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def summary(result: dict, study=None) -> dict:
    """The JSON document of one study.

    ``study, body, tables, reference, modes_needed, ranking, recommendation, errors, quadrature, runs``
    (and ``rule``, ``other``, ``threshold``, ``frame`` with ``study``), plus ``stiffened`` with the same
    evaluation keys when the stiffened runs were made.
    """
    keys = ("tables", "reference", "modes_needed", "ranking", "recommendation", "errors")
    lin = result["linear"]
    out = {"study": result["study"], "body": result.get("body")}
    if study is not None:
        out.update(rule=study.rule_bc, other=study.other_bc, threshold=study.threshold, frame=study.frame.value,
                   sets=list(study.bcs), modes=list(study.modes), t_end=study.scenario.t_end,
                   n_out=study.scenario.n_out)
    out.update({k: lin[k] for k in keys})
    out.update(quadrature=lin["quadrature"], runs=result["runs"])
    if "stiffened" in result:
        st = result["stiffened"]
        out["stiffened"] = {k: st[k] for k in keys}
    return _finite(out)


def csv_text(result: dict) -> str:
    """One row per (stiffening, comparison, n): V, V in the common frame, relative error."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["study", "stiffening", "comparison", "n", "V_m2s", "V_frame_m2s", "rel", "omega1_rad_s"])
    for key in ("linear", "stiffened"):
        if key not in result:
            continue
        ev = result[key]
        for tab, d in ev["tables"].items():
            for n, v, vf, r in zip(d["n"], d["V"], d["V_frame"], d["rel"]):
                w.writerow([result["study"], key, tab, n, f"{v:.6e}", f"{vf:.6e}", f"{r:.6e}", ""])
        for bc, e in ev["errors"].items():
            for n, v, vf, r, om in zip(e["n"], e["V"], e["V_frame"], e["rel"], e["omega1_by_n"]):
                if n in e.get("static", {}).get("not_run", ()):
                    continue       # a count below the static set's static modes: no run
                w.writerow([result["study"], key, f"{bc} vs reference", n, f"{v:.6e}", f"{vf:.6e}", f"{r:.6e}",
                            f"{om:.6g}"])
    return buf.getvalue()


def _v(value: float) -> str:
    """A V (m^2 s) in Heckmann's (2010) unit 1e-4 m^2 s, or plain when that would need a second exponent."""
    scaled = value / UNIT
    return f"{scaled:.3g}e-4 m^2 s" if 1e-3 <= abs(scaled) < 1e4 else f"{value:.3g} m^2 s"


def _row(label: str, values, fmt="{:.3g}") -> str:
    return "| " + label + " | " + " | ".join(fmt.format(v) if v is not None else "-" for v in values) + " |"


def _ranking_lines(study, ev: dict) -> list[str]:
    """The ranked table: set, modes for the threshold, error at each count, omega1, seconds per run."""
    ns = ev["ranking"][0]["n"]
    thr = f"{100 * study.threshold:g} %"
    lines = [f"| rank | set | modes for {thr} | " + " | ".join(f"n={n}" for n in ns)
             + " | omega1 [rad/s] | s per run |", "|---" * (len(ns) + 5) + "|"]
    for i, r in enumerate(ev["ranking"], 1):
        mark = " (rule)" if r["rule"] else ""
        need = r["modes_needed"] or f"not within {ns[-1]}"
        if r.get("above_again"):
            need = f"{need} (above again at {r['above_again']})"
        lines.append(f"| {i} | {r['set']}{mark} | {need} | " + " | ".join(_pct(v) for v in r["rel"])
                     + f" | {r['omega1']:.4g} | {r['seconds_per_run']:.2g} |")
    return lines


def _pct(v) -> str:
    return "-" if v is None or v != v else f"{100 * v:.3g}"


def markdown(study, result: dict, plots: dict[str, str]) -> str:
    """The Markdown section of one study: the ranking and the answer, tables A, B, C (beside published ones)."""
    lines: list = [f"## {study.name}", ""]
    lin = result["linear"]
    ref = lin["reference"]
    ns = list(study.modes)
    head = "| | " + " | ".join(str(n) for n in ns) + " |"
    sep = "|---" * (len(ns) + 1) + "|"
    pub = study.published_label
    other = f"compared with **{study.other_bc}**" if study.other_bc else "no other admissible set for tables A, B, C"
    lines += [f"Body `{study.body}`; rule's mode set: **{study.rule_bc}**; {other}. Mode sets: "
              + ", ".join(study.bcs) + f". Common frame `{study.frame.value}`, {study.scenario.t_end:g} s, "
              f"{study.scenario.n_out} output times.", ""] + [static_line(st) for st in study.static_sets] + [
              "" if study.static_sets else None,
              f"Reference: {ref['bc']} with {ref['n']} modes; check with {ref['check_n']} modes: "
              f"V = {_v(ref['V_check'])}, relative {100 * ref['rel_check']:.3g} % "
              f"(common frame {100 * ref['rel_check_frame']:.3g} %; tolerance {100 * ref['tolerance']:.3g} %). "
              f"Norm of the reference deformation {_v(ref['norm'])}, so {100 * study.threshold:g} % is "
              f"V = {_v(ref['threshold_V'])}"
              + (f" ({pub}: {study.published_threshold:g}e-4 m^2 s)." if study.published_threshold is not None
                 else "."), ""]
    names = {"A": f"n {study.other_bc} vs n {study.rule_bc}", "B": f"1 {study.other_bc} vs n {study.rule_bc}",
             "C": f"n {study.other_bc} vs 1 {study.rule_bc}"}
    for key in ("linear", "stiffened"):
        if key not in result:
            continue
        ev = result[key]
        word = "with" if key == "stiffened" else "without"
        lines += [f"### The answer ({word} geometric stiffening)", "", f"**{ev['recommendation']}**", "",
                  "Ranked: fewest modes for the threshold first (a set whose error rises above it again at a "
                  "larger count after one that stays below), then the error there; relative error of the "
                  "absolute points against the reference in %, first elastic frequency of the set, mean "
                  "seconds (derivation and simulation) per run.", ""] + _ranking_lines(study, ev) + [
                  "", f"Judged against a reference computed with the rule's own set, itself "
                  f"{100 * ev['reference']['rel_check']:.2g} % from its check: smaller differences are not "
                  "resolved.", ""]
        if ev["tables"]:
            lines += [f"### Tables A, B, C ({word} geometric stiffening), V in 1e-4 m^2 s", ""]
            for tab in ("A", "B", "C"):
                d = ev["tables"][tab]
                lines += [f"**{tab}**: {names[tab]}", "", head, sep]
                published = study.published_tables.get(tab)
                if published:
                    lines.append(_row(f"{pub} V", published[:len(ns)]))
                lines += [_row("symflex V (absolute points)", [v / UNIT for v in d["V"]]),
                          _row("symflex V (common frame)", [v / UNIT for v in d["V_frame"]]),
                          _row("relative to reference [%]", [100 * r for r in d["rel"]]), ""]
        failed = [(bc, n, why) for bc, e in ev["errors"].items() for n, why in e["failed"].items()]
        if failed:
            lines += ["Failed integrations (kept as results without V): " + "; ".join(
                f"{bc} n={n}: {why[:160]}" for bc, n, why in failed), ""]
    lines += ["### Findings (computed from the numbers above)", ""] + [f"- {f}" for f in findings(study, result)] + [""]
    q = lin["quadrature"]
    lines += ["Quadrature check (relative change of V): " + "; ".join(
        f"{k}: Simpson vs trapezoid {v['rel_change_time']:.1e}, half the time points {v['rel_change_half']:.1e}, "
        f"double axis panels {v['rel_change_axis']:.1e}" for k, v in q.items()), ""]
    runs = result["runs"]
    lines += [f"Runs: {runs['total']} ({runs['computed']} computed now, {runs['cached']} from the cache), "
              f"{runs['seconds']:.1f} s wall for all studies of the command; derivation {runs['derive_s']:.1f} s, "
              f"simulation {runs['simulate_s']:.1f} s summed over this study's runs; "
              f"{runs.get('derivations', 0)} sympy derivations (the stiffened runs of one mode count share one).", ""]
    for title, path in plots.items():
        lines += [f"![{title}]({path})", ""]
    return "\n".join(x for x in lines if x is not None)


def static_line(st) -> str:
    """What a set with static modes is, and how its coordinates are counted."""
    k = st.n_static
    if getattr(st, "method", "") == "craig-bampton":
        return (f"{st.name}: Craig-Bampton, the rule's {st.bc} conditions with the {k} constraint modes of the "
                f"interface points {', '.join(st.points)} and n - {k} fixed-interface modes: n counts every modal "
                f"coordinate (from n = {k}).")
    return (f"{st.name}: the rule's {st.bc} conditions on FE beam elements (of a beam; an FE body: its "
            "structure), the static (attachment) mode"
            f"{'' if k == 1 else 's'} of the unit load{'' if k == 1 else 's'} at {', '.join(st.points)} (with "
            f"inertia relief) and n - {k} eigenmodes: n counts every modal coordinate, so it is compared with the "
            f"other sets at equal coordinate count (from n = {k}).")


def _last_finite(values):
    finite = [(i, v) for i, v in enumerate(values) if v is not None and v == v]
    return finite[-1] if finite else (None, float("nan"))


def findings(study, result: dict) -> list[str]:
    r"""Statements about the tables, each decided by the numbers of ``result``.

    * A falls: :math:`A_{n_{max}} < A_1/4`; B flat: :math:`\max B / \min B < 1.25`;
      C falls: :math:`\min_n C_n < C_1/2` (Heckmann's (2010) pattern).
    * One limit: the rule's and the other set's errors against the reference at
      their largest finished mode count, and whether both are below the threshold.
    """
    out = []
    ref = result["linear"]["reference"]
    out.append(f"Reference converged: {ref['bc']} {ref['check_n']} vs {ref['n']} modes differ by "
               f"{100 * ref['rel_check']:.2g} % of the reference deformation (threshold "
               f"{100 * study.threshold:g} %).")
    for key in ("linear", "stiffened"):
        if key not in result:
            continue
        ev = result[key]
        word = "with" if key == "stiffened" else "without"
        need = ev["modes_needed"]
        if ev["tables"] and study.other_bc is not None:
            A, B, C = (ev["tables"][k]["V"] for k in ("A", "B", "C"))
            ia, a_last = _last_finite(A)
            fin_b = [v for v in B if v == v]
            fin_c = [v for v in C if v == v]
            a_falls = a_last < A[0] / 4
            b_flat = bool(fin_b) and max(fin_b) / min(fin_b) < 1.25
            c_falls = bool(fin_c) and min(fin_c) < C[0] / 2
            out.append(f"{word.capitalize()} stiffening: A {'falls' if a_falls else 'does not fall'} "
                       f"({_v(A[0])} -> {_v(a_last)} at n={ev['tables']['A']['n'][ia]}), "
                       f"B {'stays flat' if b_flat else 'is not flat'} "
                       f"({min(fin_b) / UNIT:.3g}..{_v(max(fin_b))}), C "
                       f"{'falls' if c_falls else 'does not fall'} (min {_v(min(fin_c))}): Heckmann's (2010) "
                       f"pattern is {'reproduced' if a_falls and b_flat and c_falls else 'not reproduced'}.")
            e_r, e_o = ev["errors"][study.rule_bc], ev["errors"][study.other_bc]
            ir, rr = _last_finite(e_r["rel"])
            io, ro = _last_finite(e_o["rel"])
            same = rr <= study.threshold and ro <= study.threshold
            out.append(f"{word.capitalize()} stiffening, limits: {study.rule_bc} n={e_r['n'][ir]} is "
                       f"{100 * rr:.2g} % and {study.other_bc} n={e_o['n'][io]} is {100 * ro:.2g} % from the "
                       "reference: " + ("both families converge to one limit." if same else
                                        "the two families converge to different limits (the comparison is not "
                                        "consistent to first order in the axial load)."))
        ns = list(study.modes)
        out += [f"{word.capitalize()} stiffening: {f}" for f in loaded_end_findings(study, ev)]
        out.append(f"{word.capitalize()} stiffening, modes for {100 * study.threshold:g} %: "
                   + ", ".join(f"{bc} {n if n else 'not within ' + str(ns[-1])}" for bc, n in need.items()) + ".")
    if "stiffened" in result:
        out.append("Physically consistent comparison: the one with geometric stiffening (the linear Ritz fields of "
                   "different floating frames differ at first order in the axial load; docs/studies.md).")
    return out


def loaded_end_findings(study, ev: dict) -> list[str]:
    r"""Why a set that holds an end the rule leaves free ranks above the rule, where a joint loads that end.

    Stated for every set ranked above the rule's whose condition at an end is ``pinned`` or ``clamped``
    where the rule's is ``free`` and a loaded point (``ComparisonStudy.loaded_points``) lies there; the
    errors are compared at the rule's count for the threshold (else the largest count both reach).
    """
    ranking = ev["ranking"]
    rule = next((r for r in ranking if r["rule"]), None)
    if rule is None or not study.loaded_points:
        return []
    length = next(b.length for b in study.system.flexible_bodies if b.name == study.body)
    rule_words = study.rule_bc.split("-")
    static = [s.name for s in study.static_sets]
    out = []
    for r in ranking[:ranking.index(rule)]:
        if r["set"] in static:
            continue
        words = r["set"].split("-")
        for k, x_end in enumerate((0.0, length)):
            points = [p for p, x in study.loaded_points if abs(x - x_end) <= 1e-9 * length]
            if not (points and rule_words[k] == "free" and words[k] in ("pinned", "clamped")):
                continue
            n = rule["modes_needed"] or _last_both(r, rule)
            if n is None:
                continue
            i = r["n"].index(n)
            text = (f"{r['set']} ranks above the rule's {study.rule_bc} ({_pct(r['rel'][i])} % against "
                    f"{_pct(rule['rel'][i])} % with {n} mode{'' if n == 1 else 's'}): it holds the end x = "
                    f"{x_end:g} (point {', '.join(points)}), which the rule leaves free but a joint there loads. "
                    "Modes free at an end carry no shear force there (w''' = 0), so a concentrated load at that "
                    "end enters them slowly; a set pinned there takes it as a reaction of its frame, and what is "
                    "left, the deflection relative to the chord under distributed loads, its modes hold after "
                    "few terms (the rule chooses from the joints' freedoms, not from their loads; "
                    "docs/studies.md, 'A loaded free end').")
            for name in static:
                e = ev["errors"][name]
                v = e["rel"][e["n"].index(n)] if n in e["n"] else float("nan")
                if v == v:
                    text += (f" {name}, the rule's set with the static mode of that load, is at {_pct(v)} % "
                             f"with {n} coordinates.")
            out.append(text)
    return out


def _last_both(a: dict, b: dict):
    both = [n for n, x, y in zip(a["n"], a["rel"], b["rel"]) if x == x and y == y]
    return both[-1] if both else None


def write_outputs(out_dir: Path, studies_and_results, plots_by_study: dict, notes: str = "") -> Path:
    """JSON and CSV per study and one ``report.md``; returns the report's path."""
    parts = ["# symflex study report", "", notes, ""]
    for study, result in studies_and_results:
        write_atomic(out_dir / f"{study.name}.json", json.dumps(summary(result, study), indent=1))
        write_atomic(out_dir / f"{study.name}.csv", csv_text(result))
        parts.append(markdown(study, result, plots_by_study.get(study.name, {})))
    path = out_dir / "report.md"
    write_atomic(path, "\n".join(parts))
    return path
