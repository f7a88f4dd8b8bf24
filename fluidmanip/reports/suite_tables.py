"""The evaluation suite's tables, in markdown, from its summary (``{model: {test set: row}}``).

Table 1 (mean ± std Chamfer per model and test set, the references beside the learned models), the
learned-physics table (leaks, poured-fraction and density gaps) and the paper's Table 3 (graph sizes per
object). Rows come from :func:`fluidmanip.experiments.suite.summarize`; a learned value that loses to a
trivial predictor is named in words (:mod:`fluidmanip.reports.comparison`).
"""

from __future__ import annotations

import json

import numpy as np

from fluidmanip.reports import comparison
from fluidmanip.trivial.registry import REFERENCES


def ground_truth_note(summary: dict) -> list[str]:
    """A warning, when the rows were scored against ground truths of different solver settings (or settings
    not recorded), naming which rows came from which; nothing when they all agree."""
    groups: dict[str, list[str]] = {}
    for m, rows in summary.items():
        for row in rows.values():
            key = json.dumps(row["solver"], sort_keys=True) if row.get("solver") else ""
            if m not in groups.setdefault(key, []):
                groups[key].append(m)
    if len(groups) < 2:
        return []
    parts = []
    for key, models in groups.items():
        if key:
            solver = json.loads(key)
            brief = ", ".join(f"{k} {solver[k]}" for k in ("friction", "film_coulomb", "coulomb", "substeps") if k in solver)
            parts.append(f"{', '.join(models)}: test sets of the solver settings recorded in their rollouts ({brief}, ...)")
        else:
            parts.append(f"{', '.join(models)}: test sets whose solver settings the results do not record (measured before they were)")
    return ["> **Rows from different ground truths.** " + "; ".join(parts) + ". Rows of different ground truths were not "
            "scored on the same episodes: compare them as orders of magnitude, not digit by digit."]


def kinds(summary: dict) -> dict[str, comparison.PredictorKind | None]:
    """Each row's kind (learned, trivial, floor) from its results."""
    return {m: comparison.kind_of(next(iter(rows.values()), {}), m) for m, rows in summary.items()}


def ordered(summary: dict) -> list[str]:
    """Learned models first, then the trivial predictors, then the floor."""
    k = kinds(summary)
    order = [comparison.LEARNED, comparison.TRIVIAL, comparison.FLOOR]
    return sorted(summary, key=lambda m: order.index(k[m]) if k[m] in order else len(order))


def table1(summary: dict, sets: list[str]) -> str:
    """Markdown Table 1: mean ± std Chamfer (mm) per model and set, the best learned value per row in bold; then
    the references' columns (marked by kind) and, in words, every learned value that loses to a trivial one."""
    models = ordered(summary)
    k = kinds(summary)
    heads = [m if k[m] is comparison.LEARNED else f"{m} ({k[m].value})" for m in models]
    lines = ["| Test set | N | " + " | ".join(heads) + " |", "|---|---|" + "---|" * len(models)]
    for name in sets:
        vals = [summary[m].get(name, {}).get("chamfer_mm_mean", np.nan) if k[m] is comparison.LEARNED else np.nan for m in models]
        best = int(np.nanargmin(vals)) if np.isfinite(vals).any() else -1
        n = next((summary[m][name]["particles"] for m in models if name in summary[m]), 0)
        cells = []
        for i, m in enumerate(models):
            if name not in summary[m]:
                cells.append("–")
                continue
            cell = f"{summary[m][name]['chamfer_mm_mean']:.2f} ± {summary[m][name]['chamfer_mm_std']:.2f}"
            cells.append(f"**{cell}**" if i == best else cell)
        lines.append(f"| {name} | {n} | " + " | ".join(cells) + " |")
    table = {name: {m: summary[m][name]["chamfer_mm_mean"] for m in models if name in summary[m]} for name in sets}
    words = comparison.verdict_lines(table, k, "Chamfer distance, mm")
    present = {m: REFERENCES[m].description for m in models if m in REFERENCES}
    if words:
        lines += ["", *words, "", *comparison.reference_legend(present)]
    note = ground_truth_note(summary)
    if note:
        lines += ["", *note]
    return "\n".join(lines) + "\n"


def physics_table(summary: dict, sets: list[str]) -> str:
    """Markdown: per model and set, the mean Chamfer (mm), the worst episode's leaks at the last frame, the mean
    share of the liquid that crossed a mesh wall at some step (tunnelling; the ground truth's in brackets),
    poured-fraction gap and density gap (the learned-physics limits: 8 mm, 1 %, 0.10, 10 %)."""
    lines = ["| model | set | Chamfer mm | leaks (max) | crossed a wall (truth) | poured gap (max) | density gap (max) |",
             "|---|---|---|---|---|---|---|"]
    for m in ordered(summary):
        rows = summary[m]
        for name in sets:
            if name not in rows:
                continue
            r = {"leak_fraction_max": np.nan, "poured_gap_max": np.nan, "density_gap_max": np.nan,
                 "crossed_fraction_mean": np.nan, "crossed_fraction_ground_truth": np.nan, **rows[name]}
            # Rows of results written before a measure existed show it as nan.
            lines.append(f"| {m} | {name} | {r['chamfer_mm_mean']:.1f} | {100 * r['leak_fraction_max']:.1f} % | "
                         f"{100 * r['crossed_fraction_mean']:.1f} % ({100 * r['crossed_fraction_ground_truth']:.1f} %) | "
                         f"{r['poured_gap_max']:.2f} | {100 * r['density_gap_max']:.0f} % |")
    return "\n".join(lines) + "\n"


TABLE3_OBJECTS = ("vase", "beaker", "wine_bottle", "martini", "wine", "teapot")


def table3(objects=TABLE3_OBJECTS, factor: float = 3.0) -> str:
    """Markdown: vertices (mesh nodes) and mesh edges per object, for our models and the baselines'
    oversampled meshes (the paper's Table 3)."""
    from fluidmanip.geometry.mesh_catalog import get_mesh
    from fluidmanip.geometry.oversample import mesh_edges, oversample

    lines = ["| object | ours: nodes | ours: edges | baselines: nodes | baselines: edges |", "|---|---|---|---|---|"]
    for name in objects:
        m = get_mesh(name)
        v, f = oversample(m.vertices, m.faces, factor)
        lines.append(f"| {name} | {len(m.vertices)} | {len(mesh_edges(m.faces))} | {len(v)} | {len(mesh_edges(f))} |")
    return "\n".join(lines) + "\n"


