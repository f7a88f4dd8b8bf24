"""Metrics of one rollout file, per episode and over the file (``fluidmanip evaluate ROLLOUTS`` reports them).

Per episode: the mean Chamfer distance over the predicted frames (frames H+1 .. T-1; the first
H + 1 frames are copied from the ground truth), the step-wise Chamfer curve, the position MSE, and
the fraction of particles inside a solid wall (leaks) at the last frame, and the mean fraction
of particles per step whose path relative to an object crosses its surface (tunnelling), for the
prediction and for the ground truth; the largest gaps of the poured fraction (liquid outside the
jug) and of the density (mean neighbour count) to the ground truth over frames. Distances are
reported in millimetres.

Every rollout file records what made it (``kind``: learned, trivial or floor, :class:`fluidmanip.rollout.PredictorKind`),
and so does every result. The references scored on the same episodes are
:func:`fluidmanip.experiments.references.reference_results`; the JSON, markdown and PNG report is
:mod:`fluidmanip.reports.evaluation_report`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fluidmanip.data.episodes import attr_text
from fluidmanip.evaluation.metrics import (chamfer_curve, crossed_between, crossed_walls, inside_solids, neighbour_density,
                                           position_mse, poured_fraction)
from fluidmanip.geometry.query import BodyMesh
from fluidmanip.graph.build import HISTORY  # frames 0..H of every rollout are ground truth
from fluidmanip.rollout import PredictorKind, open_rollouts, predictor_kind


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
        mesh = attr_text(g.attrs["object_meshes"][kin[0]])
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
        solver = json.loads(attr_text(f.attrs["solver"])) if "solver" in f.attrs else None
        for name in sorted(f["episodes"]):
            g = f["episodes"][name]
            true, pred, poses = g["positions"][()], g["predicted"][()], g["poses"][()]
            curve = chamfer_curve(pred, true)
            row = {
                "episode": name,
                "scene": attr_text(g.attrs.get("scene", "")),
                "model": attr_text(g.attrs.get("model", "")),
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
                names = [attr_text(m) for m in g.attrs["object_meshes"]]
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
        "kind": rows[0]["kind"] if rows else PredictorKind.LEARNED.value,
        "solver": solver,  # the ground truth's settings (of the episodes the rollouts were scored against)
        "definition": "Chamfer = 1/2 (mean_a min_b |a-b| + mean_b min_a |a-b|), averaged over predicted frames; mm",
        "chamfer_mm_mean": float(np.nanmean(scores)),
        "chamfer_mm_std": float(np.nanstd(scores)),
        "ms_per_step_mean": _finite_mean([r["ms_per_step"] for r in rows]),  # NaN for teacher-forced files (untimed)
        "episodes": rows,
    }
