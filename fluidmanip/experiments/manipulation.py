"""The paper's two failure cases as measurements: the cement mixer and fast rotation (tunnelling).

* ``cement_mixer``: liquid in a closed drum spinning about its horizontal axis. The liquid's angular
  velocity about the drum axis over time, in the ground truth and in each model's rollout (the
  paper's features cannot see tangential surface motion; ``surface_velocity`` models can).
* ``tunnelling``: the Vase jug tilted at multiples of the training speed; per speed, for the ground
  truth and for each model with and without the crossing projection: along the rollout, the fraction
  of particles per step that cross a wall, that crossed one at least once, and inside walls or below
  the floor at the end; and for one learned step from every true state (teacher forced), the
  fraction whose step enters or jumps a wall. The one-step measure isolates the jump over particles
  by a fast wall from a rollout's slow drift into walls (an under-trained model sinks at any speed).

Both write JSON and a PNG; every stage reads and writes files (episodes, rollouts). Every experiment
rolls the references out beside the models (:mod:`fluidmanip.trivial.registry`): the trivial predictors
everywhere, and the chaos floor where the measure is a distance to the ground truth (cement mixer, two
jugs; in the tunnelling counts the ground-truth row is the floor: it never crosses a wall). Their rows carry
``kind`` (trivial or floor), the models' ``learned``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

from fluidmanip.data.episodes import attr_text
from fluidmanip.typed_config import to_dict
from fluidmanip.files import write_json
from fluidmanip.geometry import pose
from fluidmanip.rollout import PredictorKind
from fluidmanip.trivial.registry import REFERENCES, check_model_names, reference_rollouts

TRIVIAL_ONLY = [n for n, r in REFERENCES.items() if r.kind is PredictorKind.TRIVIAL]


def _own_data(scene: str, episodes: int, seed: int, path: Path, frames: int | None = None) -> None:
    """Generate an experiment's own ground truth; a file left by an older version of the scene is redone."""
    import shutil

    from fluidmanip.data.generate import generate
    from fluidmanip.errors import DataError

    try:
        generate(scene, episodes, seed, path, frames=frames, progress=False)
    except DataError:
        path.unlink(missing_ok=True)
        shutil.rmtree(path.with_name(path.name + ".parts"), ignore_errors=True)
        generate(scene, episodes, seed, path, frames=frames, progress=False)


def _rollouts(checkpoints: dict[str, Path], data: Path, out: Path, tag: str, projected: bool | None = None,
              frames: int | None = None, teacher_forced: bool = False) -> dict[str, Path]:
    from fluidmanip.checkpoint import load, simulator_from_checkpoint
    from fluidmanip.projection import default_offset
    from fluidmanip.rollout import rollout_file

    check_model_names(checkpoints)
    paths = {}
    for name, ckpt in checkpoints.items():
        over = {}
        if projected is not None:
            over["crossing_offset"] = default_offset(load(ckpt).get("spacing", 0.006)) if projected else 0.0
        sim, _ = simulator_from_checkpoint(ckpt, **over)
        label = name if projected is None else f"{name}{' + projection' if projected else ''}"
        paths[label] = rollout_file(sim, data, out / f"{tag}-{label.replace(' + ', '_')}.h5", checkpoint=str(ckpt), model_name=label,
                                    frames=frames, progress=False, teacher_forced=teacher_forced)
    return paths


def cement_mixer(checkpoints: dict[str, Path], out: Path, episodes: int = 2, seed: int = 2, frames: int | None = None,
                 projected: bool | None = None) -> dict:
    """Angular velocity of the liquid about the drum axis over time, ground truth and each model.

    ``projected``: None keeps each checkpoint's crossing projection, True / False sets it for all.
    """
    import h5py

    from fluidmanip.evaluation.rotation import angular_velocity_curve
    from fluidmanip.viz.render import plot_curves

    out.mkdir(parents=True, exist_ok=True)
    data = out / "cement_mixer.h5"
    _own_data("cement_mixer", episodes, seed, data, frames=frames)
    rolls = _rollouts(checkpoints, data, out, "cement", projected)
    refs = reference_rollouts(data, out, "cement", frames=frames, keep=False)
    kinds = {**{k: PredictorKind.LEARNED for k in rolls}, **{k: REFERENCES[k].kind for k in refs}}
    curves: dict[str, list] = {}
    # Each rollout's own reference curve: the recording, except for the chaos floor (its at-rest rerun).
    own: dict[str, list] = {}
    for label, path in {"ground truth": None, **rolls, **refs}.items():
        with h5py.File(path or data, "r") as f:
            for name in sorted(f["episodes"]):
                g = f["episodes"][name]
                pos = g["predicted"][()] if path else g["positions"][()]
                drum = [i for i, m in enumerate(g.attrs["object_names"]) if attr_text(m) == "drum"][0]
                poses = g["poses"][()][:, drum]
                v = f["meshes"][attr_text(g.attrs["object_meshes"][drum])]["vertices"][()]
                center = pose.apply(poses, np.broadcast_to(0.5 * (v.min(0) + v.max(0)), (len(poses), 3)))
                axes = pose.quat_rotate(poses[:, 3:], np.broadcast_to([0.0, 0.0, 1.0], (len(poses), 3)))
                curves.setdefault(label, []).append(angular_velocity_curve(pos, center, axes, dt=1.0 / 60.0))
                own.setdefault(label, []).append(angular_velocity_curve(g["positions"][()], center, axes, dt=1.0 / 60.0))
                # The drum's own rate, for reference (same measure applied to its vertices).
                if label == "ground truth":
                    verts = np.stack([pose.apply(p, v) for p in poses])
                    curves.setdefault("drum", []).append(angular_velocity_curve(verts, center, axes, dt=1.0 / 60.0))
                    own.setdefault("drum", []).append(own["ground truth"][-1])
    mean = {k: np.mean(np.stack(c), 0) for k, c in curves.items()}
    spins = [float(c[-1]) for c in curves["drum"]]  # each episode's drum rate once spun up
    shown = {f"{k}, drum {w:+.1f} rad/s": c[i] for k, c in curves.items() for i, w in enumerate(spins) if k != "chaos_floor"}
    plot_curves(out / "cement_mixer_angular_velocity.png", shown, xlabel="frame",
                ylabel="angular velocity about the drum axis (rad/s)", title="cement mixer: liquid rotation per episode")
    after = slice(60, None) if len(mean["drum"]) > 60 else slice(None)  # past the 60-frame spin-up ramp
    result = {}
    for k, v in mean.items():
        per_ep = [float(np.mean(c[after])) for c in curves[k]]
        # RMS gap to the ground-truth curve of the same episode after the spin-up, averaged over episodes.
        gap = [float(np.sqrt(np.mean((c[after] - g[after]) ** 2))) for c, g in zip(curves[k], own[k])]
        result[k] = {"mean_rad_s": float(np.mean(v[after])), "episodes_rad_s": per_ep, "drum_rad_s": spins,
                     "rms_gap_to_ground_truth_rad_s": float(np.mean(gap)), "curve": v.tolist()}
        if k in kinds:
            result[k]["kind"] = kinds[k].value
    write_json(out / "cement_mixer.json", result)
    return result


# Tunnelling measures per speed: name -> evaluate_file field (suffixed _predicted / _ground_truth).
TUNNELLING_MEASURES = {
    "crossings": "crossings_per_step",  # particles crossing a mesh wall per step (fraction)
    "crossed": "crossed_fraction",  # particles that crossed a mesh wall at least once: now inside or behind it
    "wall_leaks": "wall_leak_fraction",  # inside a mesh solid at the last frame
    "floor_leaks": "floor_leak_fraction",  # below the floor plane at the last frame
    "leaks": "leak_fraction",  # inside any solid (walls or floor) at the last frame
}
# The same for one learned step from every true state (teacher forced), mean over steps.
ONE_STEP_MEASURES = {
    "step_crossings": "step_crossings",  # particles whose step crosses a mesh wall
    "step_inside": "step_wall_inside",  # inside a mesh solid after the step
    "step_below_floor": "step_below_floor",  # below the floor plane after the step
}


def tunnelling(checkpoints: dict[str, Path], out: Path, speeds=(1.0, 2.0, 4.0, 8.0), episodes: int = 2, seed: int = 2,
               frames: int | None = 200) -> dict:
    from fluidmanip.evaluation.evaluate import evaluate_file
    from fluidmanip.scenes.families import generate_config
    from fluidmanip.viz.render import plot_curves

    out.mkdir(parents=True, exist_ok=True)
    table: dict[str, dict[float, dict]] = {}
    kinds: dict[str, str] = {}
    for speed in speeds:
        # The training pour (rotation family, pouring into the cup) with every tilt rate scaled by `speed`.
        scene_dir = out / f"speed{speed:g}"
        scene_dir.mkdir(exist_ok=True)
        for i in range(episodes):
            k = next(j for j in range(i * 10, i * 10 + 50) if generate_config("rotation", seed, j).info["pour"])
            cfg = generate_config("rotation", seed, k)
            jug = cfg.objects[-1]
            motion = dict(jug.motion)
            motion["angular"] = [[int(round(f / speed)), [speed * w for w in vec]] for f, vec in motion["angular"]]
            objs = (*cfg.objects[:-1], replace(jug, motion=motion))
            cfg = replace(cfg, objects=objs, frames=frames or cfg.frames)
            (scene_dir / f"episode{i}.yaml").write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
            _own_data(str(scene_dir / f"episode{i}.yaml"), 1, seed, scene_dir / f"episode{i}.h5")
        for i in range(episodes):
            data = scene_dir / f"episode{i}.h5"
            for projected in (False, True):
                for measures, forced in ((TUNNELLING_MEASURES, False), (ONE_STEP_MEASURES, True)):
                    tag = f"ep{i}-onestep" if forced else f"ep{i}"
                    paths = _rollouts(checkpoints, data, scene_dir, tag, projected, frames, forced)
                    if not projected:  # the references have no projection to switch: once per episode and measure
                        paths.update(reference_rollouts(data, scene_dir, tag, frames=frames, teacher_forced=forced,
                                                        names=TRIVIAL_ONLY, keep=False))
                    for label, path in paths.items():
                        r = evaluate_file(path)["episodes"][0]
                        for who, key in ((label, "predicted"), ("ground truth", "ground_truth")):
                            cell = table.setdefault(who, {}).setdefault(speed, {})
                            if who == "ground truth" and (projected or label != next(iter(paths))):
                                continue
                            for k, field in measures.items():
                                cell.setdefault(k, []).append(r[f"{field}_{key}"])
                            if who != "ground truth":
                                kinds[who] = r["kind"]
    summary = {who: {str(s): {k: float(np.mean(v)) for k, v in cell.items()} for s, cell in rows.items()} for who, rows in table.items()}
    for who, rows in summary.items():
        for cell in rows.values():
            if who in kinds:
                cell["kind"] = kinds[who]
    write_json(out / "tunnelling.json", summary)
    speeds_arr = np.array(speeds, dtype=float)
    plot_curves(out / "tunnelling_crossings.png",
                {who: np.array([summary[who][str(s)]["crossings"] for s in speeds]) for who in summary},
                x=speeds_arr, xlabel="tilt speed (x training)", ylabel="particles crossing a wall per step (fraction)",
                title="tunnelling against rotation speed")
    plot_curves(out / "tunnelling_leaks.png",
                {who: np.array([summary[who][str(s)]["step_crossings"] for s in speeds]) for who in summary},
                x=speeds_arr, xlabel="tilt speed (x training)",
                ylabel="particles per step entering or jumping a wall",
                title="one learned step from the true state: leaks into or behind walls")
    return summary


def two_jugs(checkpoint: Path, out: Path, seed: int = 2, episode: int = 0, frames: int | None = None) -> dict:
    """The paper's Figure 1(b): two jugs pouring at once, and each jug's liquid simulated alone.

    The two-jug episode ``(seed, episode)`` and one scene per jug (the same objects and motions, only
    that jug's liquid) are simulated in the ground truth and rolled out with ``checkpoint``. Writes a
    snapshot grid (rows: together / jug A alone / jug B alone, ground truth and learned), a video of
    the joint scene and a JSON with each rollout's Chamfer distance, the references' beside it
    (``references``: name -> ``{chamfer_mm, kind}``).
    """
    import h5py

    from fluidmanip.evaluation.evaluate import evaluate_file
    from fluidmanip.scenes.families import generate_config
    from fluidmanip.scenes.scene_config import solo_configs
    from fluidmanip.viz.render import RenderObject, render_snapshots, render_video

    out.mkdir(parents=True, exist_ok=True)
    cfg = generate_config("two_jugs", seed, episode)
    if frames:
        cfg = replace(cfg, frames=frames)
    scenes = {"together": cfg}
    for solo in solo_configs(cfg):
        scenes[f"{solo.liquid[0].container} alone"] = solo
    rows, objects, result = [], None, {}
    for label, scene in scenes.items():
        stem = label.replace(" ", "_")
        (out / f"{stem}.yaml").write_text(yaml.safe_dump(to_dict(scene), sort_keys=False))
        data = out / f"{stem}.h5"
        _own_data(str(out / f"{stem}.yaml"), 1, seed, data)
        roll = _rollouts({"learned": Path(checkpoint)}, data, out, stem)["learned"]
        r = evaluate_file(roll)["episodes"][0]
        refs = {name: evaluate_file(p, leaks=False)["episodes"][0] for name, p in reference_rollouts(data, out, stem, keep=False).items()}
        result[label] = {"chamfer_mm": r["chamfer_mm"], "particles": r.get("particles"), "kind": r["kind"],
                         "references": {name: {"chamfer_mm": e["chamfer_mm"], "kind": e["kind"]} for name, e in refs.items()}}
        with h5py.File(roll, "r") as f:
            g = f["episodes"][sorted(f["episodes"])[0]]
            rows.append((f"ground truth: {label}", g["positions"][()]))
            rows.append((f"learned: {label}", g["predicted"][()]))
            if objects is None:
                objects = [RenderObject(name=attr_text(n), vertices=f["meshes"][attr_text(m)]["vertices"][()], faces=f["meshes"][attr_text(m)]["faces"][()],
                                        poses=g["poses"][()][:, k], is_floor=bool(g.attrs["object_plane"][k]))
                           for k, (n, m) in enumerate(zip(g.attrs["object_names"], g.attrs["object_meshes"]))]
    t = len(rows[0][1])
    render_snapshots(out / "two_jugs_solo.png", rows, objects, sorted({int(x) for x in np.linspace(5, t - 1, 5)}))
    render_video(out / "two_jugs.mp4", rows[:2], objects, stride=2, progress=False, panel_size=(480, 360))
    write_json(out / "two_jugs.json", result)
    return result
