"""`fluidmanip control pour`: MPC to a target fill level through the learned model, checked in the ground truth."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from fluidmanip.config import to_dict
from fluidmanip.scenes.config import ObjectConfig, SceneConfig, build_scene


# Particles in the jug: 1300 at 6 mm are 281 cm^3, 88 % of the Martini cup's 320 cm^3 cavity, so a
# 70 % fill is reachable (the training episodes' 1000 would cap the fill at 67 %).
POUR_PARTICLES = 1300


def pour_scene(seed: int, frames: int, particles: int = POUR_PARTICLES) -> tuple[SceneConfig, dict]:
    """Vase jug upright beside the Martini cup (the training layout), held still; and the task geometry."""
    from fluidmanip.scenes.catalog import pour_layout, count, floor
    from fluidmanip.scenes.config import FillConfig

    rng = np.random.default_rng(seed)
    jug, cup, d, pivot = pour_layout(rng, "vase", "martini")
    jug = ObjectConfig(**{**jug.__dict__, "motion": {"type": "static"}})
    axis = np.cross([0.0, 0.0, 1.0], d)
    cfg = SceneConfig(name="pour_control", objects=(floor(), cup, jug), liquid=(FillConfig("jug", count(particles, 0.006)),),
                      frames=frames, info={"family": "pour_control", "seed": seed})
    return cfg, {"axis": axis.tolist(), "pivot": list(pivot)}


def run_pour(checkpoint: Path, target: float, out: Path, frames: int = 300, seed: int = 0, settings=None,
             video: bool = True, closed_loop: bool = False) -> dict:
    """MPC pour to ``target`` (fraction of the cup); writes report.json, controls.npz, fill.png, pour.mp4.

    Open loop (the paper): the plan is applied to the learned model and the resulting jug motion is
    replayed in the ground truth. Closed loop: the plan is applied to the ground truth and every
    replanning starts from its state; the model's open-loop rollout under the same motion is kept
    for comparison.
    """
    from fluidmanip.checkpoint import simulator_from_checkpoint
    from fluidmanip.control.fill import cavity_volume, fill_fraction, in_cup
    from fluidmanip.control.mpc import MPCSettings, PourTask, open_loop, run_mpc
    from fluidmanip.geometry.query import BodyMesh
    from fluidmanip.graph.build import HISTORY
    from fluidmanip.groundtruth.params import PBFParams
    from fluidmanip.groundtruth.settling import settle
    from fluidmanip.groundtruth.solver import PBFSolver, simulate
    from fluidmanip.viz.render import plot_curves

    out.mkdir(parents=True, exist_ok=True)
    sim, ckpt = simulator_from_checkpoint(checkpoint)
    spacing = float(ckpt.get("spacing", 0.006))
    params = PBFParams(spacing=spacing)
    cfg, geo = pour_scene(seed, frames + HISTORY + 1)
    scene = build_scene(cfg, spacing, params.rest_separation)
    cup_i, jug_i = scene.index("cup"), scene.index("jug")
    cup = BodyMesh(scene.objects[cup_i].vertices, scene.objects[cup_i].faces)
    cavity = cavity_volume(cup)
    fill_fn = lambda x: fill_fraction(cup, scene.poses[0, cup_i], x, spacing, cavity)  # noqa: E731
    gt = PBFSolver(params)
    scene = settle(scene, solver=gt)  # the liquid settled in the upright jug: frame 0 of both simulators
    state = gt.init(scene)
    sim.init(scene)
    x0 = torch.as_tensor(state.positions, dtype=sim.dtype)
    task = PourTask(jug=jug_i, cup=cup_i, axis=tuple(geo["axis"]), pivot=tuple(geo["pivot"]), target=tuple(geo["pivot"]), fill=target)
    hist0 = x0.expand(HISTORY + 1, *x0.shape)
    plant = None
    if closed_loop:
        holder = [state]

        def plant(control: np.ndarray) -> np.ndarray:
            holder[0] = gt.step(holder[0], control)
            return np.array(holder[0].positions, copy=True)

    in_cup_fn = lambda x: in_cup(cup, scene.poses[0, cup_i], x)  # noqa: E731
    result = run_mpc(sim, hist0, scene.poses, task, frames, fill_fn, settings or MPCSettings(), progress=True, plant=plant,
                     in_cup_fn=in_cup_fn, particle_fill=spacing**3 / cavity)
    jug_traj = np.concatenate([np.repeat(result.jug_poses[:1], HISTORY, 0), result.jug_poses], 0)
    objects = list(cfg.objects)
    objects[jug_i] = ObjectConfig(**{**objects[jug_i].__dict__, "motion": {"type": "trajectory", "poses": jug_traj.tolist()}})
    replay_cfg = replace(cfg, objects=tuple(objects), frames=len(jug_traj))
    replay = build_scene(replay_cfg, spacing, params.rest_separation)
    if closed_loop:
        gt_positions, gt_fill = result.positions, result.fill_model
        model_positions = open_loop(sim, hist0, scene.poses, jug_i, result.jug_poses)
        model_fill = np.array([fill_fn(x) for x in model_positions])
    else:
        # Replay the optimised jug motion in the ground truth.
        gt_positions = simulate(replay, params)[HISTORY:]
        gt_fill = np.array([fill_fn(x) for x in gt_positions])
        model_positions, model_fill = result.positions, result.fill_model
    report = {
        "target": target,
        "fill_model": float(model_fill[-1]),
        "fill_ground_truth": float(gt_fill[-1]),
        "closed_loop": closed_loop,
        "stage_switch_frame": result.stage_switch,
        "frames": frames,
        "scene_seed": seed,
        "checkpoint": str(checkpoint),
        "predict_outflow": (settings or MPCSettings()).predict_outflow,
        "settings": asdict(settings or MPCSettings()),
        "plans": result.log,  # per replanning: frame, stage, cost and the switch forecast (gain, forecast final fill, growth)
    }
    np.savez(out / "controls.npz", jug_poses=result.jug_poses, angles=result.angles, fill_model=model_fill,
             fill_ground_truth=gt_fill)
    (out / "scene.json").write_text(json.dumps(to_dict(replay_cfg)))
    gt_label = "ground truth (closed loop)" if closed_loop else "ground truth replay"
    model_label = "learned model, open loop" if closed_loop else "learned plan"
    plot_curves(out / "fill.png", {model_label: model_fill, gt_label: gt_fill},
                xlabel="frame", ylabel="fill level (fraction of the cup)", title=f"MPC pour, target {target:.2f}")
    if video:
        from fluidmanip.viz.render import RenderObject, render_video

        objs = [RenderObject(o.name, o.vertices, o.faces, replay.poses[HISTORY:, k], is_floor=o.plane)
                for k, o in enumerate(replay.objects)]
        render_video(out / "pour.mp4", [(gt_label, gt_positions), (model_label, model_positions)], objs,
                     stride=2)
    tmp = out / "report.json.tmp"
    tmp.write_text(json.dumps(report, indent=1))
    os.replace(tmp, out / "report.json")
    return report
