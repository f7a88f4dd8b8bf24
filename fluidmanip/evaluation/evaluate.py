"""`fluidmanip evaluate ROLLOUTS`: metrics of a rollout file as JSON, a markdown table and a PNG.

Per episode: the mean Chamfer distance over the predicted frames (frames H+1 .. T-1; the first
H + 1 frames are copied from the ground truth), the step-wise Chamfer curve, the position MSE, and
the fraction of particles inside a solid wall (leaks) at the last frame, and the mean fraction
of particles per step whose path relative to an object crosses its surface (tunnelling), for the
prediction and for the ground truth; the largest gaps of the poured fraction (liquid outside the
jug) and of the density (mean neighbour count) to the ground truth over frames. Distances are
reported in millimetres.

Every rollout file records what made it (``kind``: learned, trivial or floor, :class:`fluidmanip.rollout.PredictorKind`),
and so does every result. :func:`reference_results` scores the references (:mod:`fluidmanip.trivial.registry`) on
the episodes and frames of a learned rollout file, so a single file's report shows them beside the model.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.errors import DataError
from fluidmanip.evaluation import comparison
from fluidmanip.evaluation.metrics import (chamfer_curve, crossed_between, crossed_walls, inside_solids, neighbour_density,
                                           position_mse, poured_fraction)
from fluidmanip.files import write_json, write_text
from fluidmanip.geometry.query import BodyMesh
from fluidmanip.graph.build import HISTORY  # frames 0..H of every rollout are ground truth
from fluidmanip.rollout import open_rollouts, predictor_kind


def _str(x) -> str:
    return x.decode() if isinstance(x, bytes) else str(x)


def _finite_mean(values) -> float:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def _physics(f, g, true: np.ndarray, pred: np.ndarray, poses: np.ndarray) -> dict:
    """Poured-fraction and density gaps of one rollout episode (frames after the copied history).

    ``poured_gap``: the largest gap, over frames, of the share of the liquid outside the first kinematic
    object's body-frame bounding box (its jug); ``density_gap``: the largest relative gap of the mean
    neighbour count within 1.5 spacings; both with their per-frame curves.
    """
    frames = slice(HISTORY + 1, len(true))
    out = {}
    spacing = float(f.attrs.get("spacing", 0.006))
    dens_t = neighbour_density(true[frames], 1.5 * spacing)
    dens_p = neighbour_density(pred[frames], 1.5 * spacing)
    out["density_gap"] = float(np.max(np.abs(dens_p - dens_t) / np.maximum(dens_t, 1e-9))) if len(dens_t) else float("nan")
    out["density_curve_ground_truth"] = dens_t.tolist()
    out["density_curve_predicted"] = dens_p.tolist()
    kin = [k for k, v in enumerate(g.attrs["object_kinematic"]) if bool(v)]
    if kin:
        mesh = _str(g.attrs["object_meshes"][kin[0]])
        verts = f["meshes"][mesh]["vertices"][()]
        pt = poured_fraction(true[frames], poses[frames, kin[0]], verts)
        pp = poured_fraction(pred[frames], poses[frames, kin[0]], verts)
        out["poured_gap"] = float(np.max(np.abs(pp - pt))) if len(pt) else float("nan")
        out["poured_curve_ground_truth"] = pt.tolist()
        out["poured_curve_predicted"] = pp.tolist()
    return out


def evaluate_file(path: str | Path, leaks: bool = True) -> dict:
    """Metrics of every episode of a rollout file, and their mean and std."""
    rows = []
    with open_rollouts(path) as f:
        solver = json.loads(_str(f.attrs["solver"])) if "solver" in f.attrs else None
        for name in sorted(f["episodes"]):
            g = f["episodes"][name]
            true, pred, poses = g["positions"][()], g["predicted"][()], g["poses"][()]
            curve = chamfer_curve(pred, true)
            row = {
                "episode": name,
                "scene": _str(g.attrs.get("scene", "")),
                "model": _str(g.attrs.get("model", "")),
                "kind": predictor_kind(g.attrs).value,
                "particles": int(true.shape[1]),
                "frames": int(true.shape[0]),
                "chamfer_mm": float(np.mean(curve[HISTORY + 1:]) * 1e3) if len(curve) > HISTORY + 1 else float("nan"),
                "position_rmse_mm": float(np.sqrt(np.mean(position_mse(pred, true)[HISTORY + 1:])) * 1e3),
                "ms_per_step": float(g.attrs.get("ms_per_step", float("nan"))),
                "chamfer_curve_mm": (curve * 1e3).tolist(),
            }
            row.update(_physics(f, g, true, pred, poses))
            if leaks:
                names = [_str(m) for m in g.attrs["object_meshes"]]
                planes = [bool(p) for p in g.attrs["object_plane"]]
                bodies = [None if p else BodyMesh(f["meshes"][m]["vertices"][()], f["meshes"][m]["faces"][()])
                          for m, p in zip(names, planes)]
                if bool(g.attrs.get("teacher_forced", False)):
                    # One learned step from each true state: tunnelling by that step alone, free of rollout drift.
                    nxt = slice(HISTORY + 1, len(true))
                    for key, x in (("predicted", pred), ("ground_truth", true)):
                        crossed = crossed_between(true[HISTORY:-1], x[nxt], poses[HISTORY:-1], poses[nxt], bodies)
                        walls, floors = inside_solids(x[nxt], poses[nxt], bodies, planes)
                        row[f"step_crossings_{key}"] = float(crossed.mean()) if crossed.size else 0.0
                        row[f"step_wall_inside_{key}"] = float(walls.mean()) if walls.size else 0.0
                        row[f"step_below_floor_{key}"] = float(floors.mean()) if floors.size else 0.0
                    rows.append(row)
                    continue
                last = slice(len(true) - 1, len(true))
                for key, x in (("predicted", pred), ("ground_truth", true)):
                    walls, floors = inside_solids(x[last], poses[last], bodies, planes)
                    row[f"leak_fraction_{key}"] = float((walls | floors).mean())
                    row[f"wall_leak_fraction_{key}"] = float(walls.mean())  # inside a mesh solid at the end
                    row[f"floor_leak_fraction_{key}"] = float(floors.mean())  # below a floor plane at the end
                    # Tunnelling: particles per step whose body-relative path crosses a mesh surface (mean over
                    # steps), and the share of particles that crossed one at least once over the rollout.
                    crossed = crossed_walls(x[HISTORY:], poses[HISTORY:], bodies)
                    row[f"crossings_per_step_{key}"] = float(crossed.mean()) if crossed.size else 0.0
                    row[f"crossed_fraction_{key}"] = float(crossed.any(0).mean()) if crossed.size else 0.0
            rows.append(row)
    scores = np.array([r["chamfer_mm"] for r in rows])
    return {
        "file": str(path),
        "kind": rows[0]["kind"] if rows else comparison.LEARNED.value,
        "solver": solver,  # the ground truth's settings (of the episodes the rollouts were scored against)
        "definition": "Chamfer = 1/2 (mean_a min_b |a-b| + mean_b min_a |a-b|), averaged over predicted frames; mm",
        "chamfer_mm_mean": float(np.nanmean(scores)),
        "chamfer_mm_std": float(np.nanstd(scores)),
        "ms_per_step_mean": _finite_mean([r["ms_per_step"] for r in rows]),  # NaN for teacher-forced files (untimed)
        "episodes": rows,
    }


def reference_results(path: str | Path, out_dir: str | Path, leaks: bool = False, device: str = "cpu") -> dict[str, dict]:
    """Results of every reference on the episodes and frames of the rollout file ``path``, by name.

    Their rollout files (``out_dir/<name>-<stem>.h5``, kept when present) start from the file's source episodes
    (its ``source`` attribute), so they see the same copied frames and controls as the model.
    """
    from fluidmanip.trivial.registry import reference_rollouts  # the registry imports the ground truth: only here

    with open_rollouts(path) as f:
        source = Path(_str(f.attrs.get("source", "")))
        names = sorted(f["episodes"])
        frames = min(int(f["episodes"][n]["predicted"].shape[0]) for n in names)
    if not source.is_file():
        raise DataError(f"the episodes {path} was rolled out on ({source}) are missing: the references need them")
    with EpisodeFile(source) as ef:
        index = [ef.names.index(n) for n in names if n in ef.names]
    files = reference_rollouts(source, out_dir, Path(path).stem, frames=frames, episodes=index, device=device)
    return {name: evaluate_file(p, leaks=leaks) for name, p in files.items()}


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
    ``references`` (:func:`reference_results`), their results go into the JSON (``references``), the table and
    the figure (mean curves) too."""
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
