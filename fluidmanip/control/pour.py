"""`fluidmanip control pour`: MPC to a target fill level through the learned model, checked in the ground truth."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np
import torch

from fluidmanip.atomic import atomic_file
from fluidmanip.typed_config import to_dict
from fluidmanip.scenes.scene_config import ObjectConfig, SceneConfig, build_scene
from fluidmanip.scenes.scene import Scene


# Particles in the jug: 1300 at 6 mm are 281 cm^3, 88 % of the Martini cup's 320 cm^3 cavity, so a
# 70 % fill is reachable (the training episodes' 1000 would cap the fill at 67 %).
POUR_PARTICLES = 1300


def pour_scene(seed: int, frames: int, particles: int = POUR_PARTICLES) -> tuple[SceneConfig, dict]:
    """Vase jug upright beside the Martini cup (the training layout), held still; and the task geometry."""
    from fluidmanip.scenes.families import pour_layout, count, floor
    from fluidmanip.scenes.scene_config import FillConfig

    rng = np.random.default_rng(seed)
    jug, cup, d, pivot = pour_layout(rng, "vase", "martini")
    jug = ObjectConfig(**{**jug.__dict__, "motion": {"type": "static"}})
    axis = np.cross([0.0, 0.0, 1.0], d)
    cfg = SceneConfig(name="pour_control", objects=(floor(), cup, jug), liquid=(FillConfig("jug", count(particles, 0.006)),),
                      frames=frames, info={"family": "pour_control", "seed": seed})
    return cfg, {"axis": axis.tolist(), "pivot": list(pivot)}


@dataclass
class PourSetup:
    """Everything a pour needs before planning: the scene at frame 0, both simulators and the task."""

    cfg: SceneConfig  # the scene's config (the replay rebuilds it with the planned jug motion)
    scene: Scene  # the settled scene: frame 0 of the ground truth and of the learned model
    sim: object  # the learned simulator (fluidmanip.simulator.LearnedSimulator)
    params: object  # ground-truth settings (PBFParams)
    gt: object  # the ground-truth solver, initialised at frame 0 (the closed-loop plant)
    state0: object  # its frame-0 State
    task: object  # PourTask
    hist0: torch.Tensor  # [H + 1, N, 3] the learned model's starting history (at rest)
    fill_fn: Callable  # positions [N, 3] -> fraction of the cup filled
    in_cup_fn: Callable  # positions [N, 3] -> [N] bool, inside the cup
    particle_fill: float  # the fill one particle adds

    @property
    def spacing(self) -> float:
        return self.params.spacing


def setup_pour(checkpoint: Path, target: float, frames: int, seed: int = 0, project_crossings: bool = False) -> PourSetup:
    """Stage 1, set-up: the pour scene for ``frames`` planned frames, settled once for both simulators.
    ``project_crossings``: the learned model plans and rolls out with the crossing projection on (at the
    checkpoint's offset when it has one, else :func:`fluidmanip.projection.default_offset`)."""
    from fluidmanip.checkpoint import simulator_from_checkpoint
    from fluidmanip.control.cup import cavity_volume, fill_fraction, in_cup
    from fluidmanip.control.mpc import PourTask
    from fluidmanip.geometry.query import BodyMesh
    from fluidmanip.graph.build import HISTORY
    from fluidmanip.groundtruth.params import PBFParams
    from fluidmanip.groundtruth.settling import settle
    from fluidmanip.groundtruth.solver import PBFSolver

    from fluidmanip.checkpoint import load
    from fluidmanip.projection import default_offset

    over = {}
    if project_crossings:
        ck = load(checkpoint)
        baked = float(ck.get("graph", {}).get("crossing_offset", 0.0) or 0.0)
        over = {"crossing_offset": baked if baked > 0 else default_offset(float(ck.get("spacing", 0.006)))}
    sim, ckpt = simulator_from_checkpoint(checkpoint, **over)
    spacing = float(ckpt.get("spacing", 0.006))
    params = PBFParams(spacing=spacing)
    cfg, geo = pour_scene(seed, frames + HISTORY + 1)
    scene = build_scene(cfg, spacing, params.rest_separation)
    cup_i, jug_i = scene.index("cup"), scene.index("jug")
    cup = BodyMesh(scene.objects[cup_i].vertices, scene.objects[cup_i].faces)
    cavity = cavity_volume(cup)
    cup_pose = scene.poses[0, cup_i]
    gt = PBFSolver(params)
    scene = settle(scene, solver=gt)  # the liquid settled in the upright jug: frame 0 of both simulators
    state = gt.init(scene)
    sim.init(scene)
    x0 = torch.as_tensor(state.positions, dtype=sim.dtype)
    task = PourTask(jug=jug_i, cup=cup_i, axis=tuple(geo["axis"]), pivot=tuple(geo["pivot"]), target=tuple(geo["pivot"]), fill=target)
    return PourSetup(cfg, scene, sim, params, gt, state, task, x0.expand(HISTORY + 1, *x0.shape),
                     lambda x: fill_fraction(cup, cup_pose, x, spacing, cavity), lambda x: in_cup(cup, cup_pose, x),
                     spacing**3 / cavity)


def plan_pour(setup: PourSetup, frames: int, settings=None, closed_loop: bool = False):
    """Stage 2, run: MPC through the learned model, applied to the model itself (open loop) or to the ground truth
    (closed loop, every replanning from its state). Returns the :class:`fluidmanip.control.mpc.MPCResult`."""
    from fluidmanip.control.mpc import MPCSettings, run_mpc

    plant = None
    if closed_loop:
        holder = [setup.state0]

        def plant(control: np.ndarray) -> np.ndarray:
            holder[0] = setup.gt.step(holder[0], control)
            return np.array(holder[0].positions, copy=True)

    return run_mpc(setup.sim, setup.hist0, setup.scene.poses, setup.task, frames, setup.fill_fn, settings or MPCSettings(),
                   progress=True, plant=plant, in_cup_fn=setup.in_cup_fn, particle_fill=setup.particle_fill)


@dataclass
class PourReplay:
    """Both simulators under the applied jug motion, frame 0 = the start of planning."""

    cfg: SceneConfig  # the scene with the applied jug trajectory
    scene: Scene  # built from it (the poses the video shows)
    gt_positions: np.ndarray  # [T, N, 3] ground truth (replayed, or the closed-loop plant's)
    gt_fill: np.ndarray  # [T]
    model_positions: np.ndarray  # [T, N, 3] the learned model (its plan, or its open-loop rollout)
    model_fill: np.ndarray  # [T]


def replay_pour(setup: PourSetup, result, closed_loop: bool = False) -> PourReplay:
    """Stage 3, replay: open loop, the planned jug motion replayed in the ground truth; closed loop, the learned
    model's open-loop rollout under the motion that was flown."""
    from fluidmanip.control.mpc import open_loop
    from fluidmanip.graph.build import HISTORY
    from fluidmanip.groundtruth.solver import simulate

    jug_i = setup.task.jug
    jug_traj = np.concatenate([np.repeat(result.jug_poses[:1], HISTORY, 0), result.jug_poses], 0)
    objects = list(setup.cfg.objects)
    objects[jug_i] = ObjectConfig(**{**objects[jug_i].__dict__, "motion": {"type": "trajectory", "poses": jug_traj.tolist()}})
    replay_cfg = replace(setup.cfg, objects=tuple(objects), frames=len(jug_traj))
    replay = build_scene(replay_cfg, setup.spacing, setup.params.rest_separation)
    if closed_loop:
        gt_positions, gt_fill = result.positions, result.fill_model
        model_positions = open_loop(setup.sim, setup.hist0, setup.scene.poses, jug_i, result.jug_poses)
        model_fill = np.array([setup.fill_fn(x) for x in model_positions])
    else:
        gt_positions = simulate(replay, setup.params)[HISTORY:]
        gt_fill = np.array([setup.fill_fn(x) for x in gt_positions])
        model_positions, model_fill = result.positions, result.fill_model
    return PourReplay(replay_cfg, replay, gt_positions, gt_fill, model_positions, model_fill)


def report_pour(out: Path, checkpoint: Path, target: float, frames: int, seed: int, settings, closed_loop: bool, result,
                rep: PourReplay, video: bool = True, projected: bool = False) -> dict:
    """Stage 4, report: report.json, controls.npz, scene.json, fill.png and (``video``) pour.mp4 in ``out``."""
    from fluidmanip.control.mpc import MPCSettings
    from fluidmanip.graph.build import HISTORY
    from fluidmanip.viz.render import plot_curves

    out.mkdir(parents=True, exist_ok=True)
    settings = settings or MPCSettings()
    report = {
        "target": target,
        "fill_model": float(rep.model_fill[-1]),
        "fill_ground_truth": float(rep.gt_fill[-1]),
        "closed_loop": closed_loop,
        "stage_switch_frame": result.stage_switch,
        "frames": frames,
        "scene_seed": seed,
        "checkpoint": str(checkpoint),
        "predict_outflow": settings.predict_outflow,
        "projected": projected,  # the learned model planned with the crossing projection on
        "settings": asdict(settings),
        "plans": result.log,  # per replanning: frame, stage, cost and the switch forecast (gain, forecast final fill, growth)
    }
    np.savez(out / "controls.npz", jug_poses=result.jug_poses, angles=result.angles, fill_model=rep.model_fill,
             fill_ground_truth=rep.gt_fill)
    (out / "scene.json").write_text(json.dumps(to_dict(rep.cfg)))
    gt_label = "ground truth (closed loop)" if closed_loop else "ground truth replay"
    model_label = "learned model, open loop" if closed_loop else "learned plan"
    plot_curves(out / "fill.png", {model_label: rep.model_fill, gt_label: rep.gt_fill},
                xlabel="frame", ylabel="fill level (fraction of the cup)", title=f"MPC pour, target {target:.2f}")
    if video:
        from fluidmanip.viz.render import RenderObject, render_video

        objs = [RenderObject(o.name, o.vertices, o.faces, rep.scene.poses[HISTORY:, k], is_floor=o.plane)
                for k, o in enumerate(rep.scene.objects)]
        render_video(out / "pour.mp4", [(gt_label, rep.gt_positions), (model_label, rep.model_positions)], objs,
                     stride=2)
    with atomic_file(out / "report.json") as tmp:
        tmp.write_text(json.dumps(report, indent=1))
    return report


def run_pour(checkpoint: Path, target: float, out: Path, frames: int = 300, seed: int = 0, settings=None,
             video: bool = True, closed_loop: bool = False, project_crossings: bool = False) -> dict:
    """MPC pour to ``target`` (fraction of the cup); writes report.json, controls.npz, fill.png, pour.mp4.

    Open loop (the paper): the plan is applied to the learned model and the resulting jug motion is
    replayed in the ground truth. Closed loop: the plan is applied to the ground truth and every
    replanning starts from its state; the model's open-loop rollout under the same motion is kept
    for comparison. The stages: :func:`setup_pour`, :func:`plan_pour`, :func:`replay_pour`, :func:`report_pour`.
    """
    out.mkdir(parents=True, exist_ok=True)
    setup = setup_pour(checkpoint, target, frames, seed, project_crossings)
    result = plan_pour(setup, frames, settings, closed_loop)
    rep = replay_pour(setup, result, closed_loop)
    report = report_pour(out, checkpoint, target, frames, seed, settings, closed_loop, result, rep, video,
                         projected=setup.sim.settings.crossing_offset > 0)
    return report
