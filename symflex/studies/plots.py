"""PNG plots of comparison studies (matplotlib, Agg backend), written atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from symflex.atomic import atomic_open


def _save(fig, path: Path) -> None:
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, dpi=110, format="png")


#: Axis-label words for the common frames.
_FRAME_WORDS = {"chord": "chord frame", "pinned-mean": "mean axis through the pin", "tangent": "tangent frame at the root",
                "mean": "mean axis"}


def _bc_label(study, bc: str) -> str:
    return f"{bc} (rule)" if bc == study.rule_bc else bc


def write_plots(study, result: dict, out_dir: Path) -> dict[str, str]:
    """Probe deflection over time (or crank angle) and V against n; returns {title: file name}.

    One colour per mode set (deflection, errors) or per table (A, B, C); the
    line style tells the stiffening setting (solid: with, dotted: without) or
    Heckmann's (2010) values (dashed crosses).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    files = {}
    keys = [k for k in ("linear", "stiffened") if k in result]
    where = f"point {study.probe}" if isinstance(study.probe, str) else \
        {0.5: "mid-point", 0.0: "end-point", 1.0: "end-point"}.get(study.probe, f"x = {study.probe:g} L")
    frame = _FRAME_WORDS.get(study.frame.value, study.frame.value + " frame")
    ref = result[keys[0]]["reference"]
    fig, axes = plt.subplots(1, len(keys), figsize=(7 * len(keys), 4), squeeze=False)
    for ax, key in zip(axes[0], keys):
        s = result[key]["series"]
        t = np.asarray(s["t"])
        xs, xlabel = (np.degrees(study.abscissa_speed * t), "crank angle [deg]") if study.abscissa_speed else \
            (t, "time [s]")
        for label, vals in s.items():
            if label.startswith(tuple(bc + " " for bc in (study.rule_bc, study.other_bc) if bc)):
                bc = label.rsplit(" ", 1)[0]
                ax.plot(xs, 1e3 * np.asarray(vals), lw=1, label=label.replace(bc, _bc_label(study, bc), 1))
        # drawn last and dashed: the converged runs lie on top of it otherwise
        ax.plot(xs, 1e3 * np.asarray(s["reference"]), "k--", lw=1.2, zorder=5,
                label=f"reference ({ref['bc']} n={ref['n']})")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"{where} transverse deflection [mm]\n({frame})")
        ax.set_title(f"{study.name}: {study.body} {where}, {'with' if key == 'stiffened' else 'without'} stiffening")
        ax.legend(fontsize=7)
    fig.tight_layout()
    name = f"{study.name}_deflection.png"
    _save(fig, out_dir / name)
    plt.close(fig)
    files[f"{study.name}: {where} deflection"] = name

    style = {"stiffened": ("-", "o", "with stiffening"), "linear": (":", ".", "without")}
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(15, 4.5))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, tab in enumerate(("A", "B", "C") if result[keys[0]]["tables"] else ()):
        c = colours[i % len(colours)]
        for key in keys:
            d = result[key]["tables"][tab]
            ls, mk, word = style[key]
            a1.semilogy(d["n"], np.asarray(d["V"], float) / 1e-4, ls=ls, marker=mk, color=c,
                        label=f"{tab} symflex, {word}")
        if tab in study.published_tables:
            n = result[keys[0]]["tables"][tab]["n"]
            a1.semilogy(n, study.published_tables[tab][:len(n)], ls="--", marker="x", color=c, label=f"{tab} {study.published_label}")
    a1.set_xlabel("number of modes n")
    a1.set_ylabel("V [1e-4 m^2 s]")
    a1.set_title(f"tables A, B, C: {study.other_bc} vs {study.rule_bc}" + (
        f"\n({study.published_label}: its own model)" if study.published_tables else ""), fontsize=10)
    if result[keys[0]]["tables"]:
        a1.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    else:
        a1.text(0.5, 0.5, "no other admissible set: no tables A, B, C", ha="center", transform=a1.transAxes)
    for i, bc in enumerate(result[keys[0]]["errors"]):
        c = colours[i % len(colours)]
        for key in keys:
            e = result[key]["errors"][bc]
            ls, mk, word = style[key]
            a2.semilogy(e["n"], 100 * np.asarray(e["rel"], float), ls=ls, marker=mk, color=c,
                        label=f"{_bc_label(study, bc)}, {word}")
    a2.axhline(100 * study.threshold, color="k", lw=0.8, label=f"{100 * study.threshold:g} % threshold")
    a2.set_xlabel("number of modes n")
    a2.set_ylabel("V / int int ||d_ref|| dx dt [%]")
    a2.set_title(f"each mode set against the reference ({ref['bc']} n={ref['n']})", fontsize=10)
    a2.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    name = f"{study.name}_V.png"
    _save(fig, out_dir / name)
    plt.close(fig)
    files[f"{study.name}: V against n"] = name
    return files
