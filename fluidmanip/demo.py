"""`fluidmanip demo`: a held-out pour, simulated by the ground truth and by the shipped learned model.

Writes to the output folder: ``pour.h5`` (ground truth), ``rollout.h5`` (both trajectories),
``demo.mp4`` (ground truth | learned, side by side), ``demo.png`` (snapshots), the references' rollouts
(``<name>-rollout.h5``: the trivial predictors and the chaos floor, :mod:`fluidmanip.trivial.registry`), and
the evaluation report ``demo.json`` / ``demo.md`` / ``demo.png``-style curve ``demo-chamfer.png``. It prints
the learned Chamfer distance beside the best trivial predictor's and the chaos floor's, and says so when the
model loses to a trivial predictor.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import yaml

from fluidmanip.typed_config import to_dict

ASSETS = Path(__file__).parent / "assets"
DEMO_CHECKPOINT = ASSETS / "demo_model.pt"
DEMO_SEED = 7  # training data uses seeds 1 (train) and 2 (test): this episode is held out


def held_out_pour(seed: int, frames: int):
    """The first episode of the rotation family under ``seed`` that pours into the cup."""
    from dataclasses import replace

    from fluidmanip.scenes.families import generate_config

    for i in range(100):
        cfg = generate_config("rotation", seed, i)
        if cfg.info["pour"]:
            return replace(cfg, frames=frames)
    raise RuntimeError("no pouring episode found")


def run_demo(out: Path, frames: int = 240, seed: int = DEMO_SEED, checkpoint: Path | None = None, video: bool = True) -> dict:
    from fluidmanip.data.episodes import EpisodeFile
    from fluidmanip.data.generate import generate
    from fluidmanip.errors import DataError
    from fluidmanip.reports import comparison
    from fluidmanip.evaluation.evaluate import evaluate_file
    from fluidmanip.experiments.references import reference_results
    from fluidmanip.reports.evaluation_report import write_report
    from fluidmanip.rollout import rollout_file
    from fluidmanip.checkpoint import simulator_from_checkpoint
    from fluidmanip.viz.episode import episode_objects, snapshot_frames
    from fluidmanip.viz.render import render_snapshots, render_video

    checkpoint = Path(checkpoint or DEMO_CHECKPOINT)
    if not checkpoint.is_file():
        raise DataError(f"the demo model {checkpoint} is missing; reinstall fluidmanip or pass --checkpoint")
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("pour.h5", "*rollout.h5"):  # a previous demo may have used other settings
        for p in out.glob(stale):
            p.unlink()
    scene_file = out / "pour.yaml"
    scene_file.write_text(yaml.safe_dump(to_dict(held_out_pour(seed, frames)), sort_keys=False))
    t0 = time.perf_counter()
    gt = generate(str(scene_file), 1, seed, out / "pour.h5", progress=True)
    t1 = time.perf_counter()
    sim, ckpt = simulator_from_checkpoint(checkpoint)
    rollout_file(sim, out / "pour.h5", out / "rollout.h5", checkpoint=str(checkpoint), model_name=ckpt["variant"])
    t2 = time.perf_counter()
    result = evaluate_file(out / "rollout.h5")
    references = reference_results(out / "rollout.h5", out)
    write_report(result, out, "demo", references)
    (out / "demo.png").rename(out / "demo-chamfer.png")
    with EpisodeFile(out / "pour.h5") as ef:
        ep = ef.load(0)
    import h5py

    with h5py.File(out / "rollout.h5", "r") as f:
        pred = f["episodes"][ep.name]["predicted"][()]
    panels = [("ground truth (PBF)", ep.positions), (f"learned ({ckpt['variant']})", pred)]
    objects = episode_objects(ep)
    render_snapshots(out / "demo.png", panels, objects, snapshot_frames(len(pred)))
    if video:
        render_video(out / "demo.mp4", panels, objects, stride=2, fps=30)
    t3 = time.perf_counter()
    row = result["episodes"][0]
    chamfer = {name: r["chamfer_mm_mean"] for name, r in references.items()}
    kinds = {name: comparison.PredictorKind(r["kind"]) for name, r in references.items()}
    trivial = comparison.best(chamfer, kinds, comparison.TRIVIAL)
    floor = comparison.best(chamfer, kinds, comparison.FLOOR)
    report = {
        "particles": row["particles"],
        "frames": row["frames"],
        "chamfer_mm": round(row["chamfer_mm"], 3),
        "best_trivial": {"name": trivial[0], "chamfer_mm": round(trivial[1], 3)},
        "chaos_floor_mm": round(floor[1], 3),
        "references_mm": {name: round(v, 3) for name, v in chamfer.items()},
        "learned_ms_per_step": round(row["ms_per_step"], 1),
        "ground_truth_ms_per_frame": round(gt["ms_per_frame"], 1),
        "seconds": {"ground_truth": round(t1 - t0, 1), "rollout": round(t2 - t1, 1), "render": round(t3 - t2, 1)},
        "out": str(out),
    }
    verdict = "beats" if row["chamfer_mm"] < trivial[1] else "LOSES TO"
    print(f"Chamfer distance: learned {row['chamfer_mm']:.1f} mm | best trivial predictor ({trivial[0]}) {trivial[1]:.1f} mm | "
          f"chaos floor {floor[1]:.1f} mm: the learned model {verdict} the best trivial predictor")
    print(json.dumps(report, indent=2))
    return report
