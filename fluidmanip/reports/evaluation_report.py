"""The report of one rollout file: ``stem.json``, a markdown table ``stem.md`` and the Chamfer curve ``stem.png``.

Written from the results of :func:`fluidmanip.evaluation.evaluate.evaluate_file` and, optionally, the references'
results on the same episodes (:func:`fluidmanip.experiments.references.reference_results`); a learned value that
loses to a trivial predictor is named in words under the table (:mod:`fluidmanip.reports.comparison`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fluidmanip.files import write_json, write_text
from fluidmanip.reports import comparison


def markdown(result: dict, references: dict[str, dict] | None = None) -> str:
    """Per-episode table of ``result``; with ``references``, their mean rows below it and, in words, whether
    the model loses to a trivial predictor."""
    nan = float("nan")
    lines = ["| episode | scene | N | Chamfer (mm) | RMSE (mm) | leaks pred | leaks GT | crossings/step pred | crossings/step GT | ms/step |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in result["episodes"]:
        lines.append(f"| {r['episode']} | {r['scene']} | {r['particles']} | {r['chamfer_mm']:.2f} | {r['position_rmse_mm']:.2f} | "
                     f"{r.get('leak_fraction_predicted', nan):.3f} | {r.get('leak_fraction_ground_truth', nan):.3f} | "
                     f"{r.get('crossings_per_step_predicted', nan):.4f} | {r.get('crossings_per_step_ground_truth', nan):.4f} | "
                     f"{r['ms_per_step']:.1f} |")
    lines.append(f"| **mean ± std** | | | **{result['chamfer_mm_mean']:.2f} ± {result['chamfer_mm_std']:.2f}** | | | | | | "
                 f"{result['ms_per_step_mean']:.1f} |")
    if references:
        label = (result["episodes"][0]["model"] if result["episodes"] else "") or "model"
        for name, r in references.items():
            lines.append(f"| {name} ({r['kind']}) | | | {r['chamfer_mm_mean']:.2f} ± {r['chamfer_mm_std']:.2f} | | | | | | |")
        values = {label: result["chamfer_mm_mean"], **{n: r["chamfer_mm_mean"] for n, r in references.items()}}
        kinds = {label: comparison.PredictorKind(result.get("kind", "learned")),
                 **{n: comparison.PredictorKind(r["kind"]) for n, r in references.items()}}
        lines += ["", *comparison.verdict_lines({"mean over episodes": values}, kinds, "Chamfer distance", "{:.2f}")]
    return "\n".join(lines) + "\n"


def write_report(result: dict, out_dir: str | Path, stem: str = "evaluation", references: dict[str, dict] | None = None) -> list[Path]:
    """``stem.json``, ``stem.md`` and ``stem.png`` (step-wise Chamfer, median and MAD band) in ``out_dir``; with
    ``references`` (:func:`fluidmanip.experiments.references.reference_results`), their results go into the JSON
    (``references``), the table and the figure (mean curves) too."""
    from fluidmanip.viz.render import plot_curves  # matplotlib and the renderer: only when a report is drawn

    out_dir = Path(out_dir)
    paths = [out_dir / f"{stem}.json", out_dir / f"{stem}.md", out_dir / f"{stem}.png"]
    write_json(paths[0], {**result, "references": references} if references else result)
    write_text(paths[1], markdown(result, references))
    length = min(len(r["chamfer_curve_mm"]) for r in result["episodes"])
    curves = np.array([r["chamfer_curve_mm"][:length] for r in result["episodes"]])
    med = np.median(curves, 0)
    mad = np.median(np.abs(curves - med), 0)
    label = result["episodes"][0]["model"] or "model"
    lines = {label: curves.mean(0)}
    for name, r in (references or {}).items():
        lines[name] = np.mean([e["chamfer_curve_mm"][:length] for e in r["episodes"]], 0)
    plot_curves(paths[2], lines, {label: (np.maximum(med - mad, 0), med + mad)}, xlabel="frame",
                ylabel="Chamfer distance (mm)", title="step-wise Chamfer (mean; band: median ± MAD)")
    return paths
