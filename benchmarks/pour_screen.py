"""A pour screen: the first frames of episodes, raw network, against the truth. Minutes per checkpoint.

    python benchmarks/pour_screen.py CHECKPOINT EPISODES.h5 [--episodes 0,1] [--frames 200] [--container jug]
        [--receiver cup] [--memory-smooth checkpoint|on|off] [--out S.json]

For each episode: the Chamfer distance (mm) averaged over the frames and at the last one, the largest gap of the
poured fraction (share of the liquid outside the container's body-frame bounding box) and that fraction at a few
frames, model / truth, how fast the liquid in the container moves relative to its walls at a few frames (RMS mm per
frame in its body frame, model / truth: a network that damps the liquid against its walls pours late), the largest
relative gap of the mean neighbour count within 1.5 spacings, and the share of the liquid in the receiver's
bounding box at the last frame, model / truth (a pour that turns to spray misses it).
The raw network: no crossing projection, ``floor_catch`` on. ``--memory-smooth`` switches the support memory's
pair weighting (``graph.memory.pair_weight``) on or off for a checkpoint trained either way.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

REPORT = (60, 90, 120, 150)
MOTION = (60, 90)  # frames of the motion in the container: the tilt has begun, the truth has not yet poured


def screen_episode(sim, ep, frames: int, container: int, receiver: int | None, radius: float) -> dict:
    """The screen's figures for one episode (``sim`` already holds its meshes)."""
    import numpy as np

    from fluidmanip.evaluation.metrics import chamfer_curve, motion_in_container, neighbour_density, poured_fraction
    from fluidmanip.geometry import pose
    from fluidmanip.graph.build import HISTORY
    from fluidmanip.rollout import rollout

    if frames > len(ep.positions):
        raise ValueError(f"the episode has {len(ep.positions)} frames, fewer than the {frames} asked for")
    true = ep.positions[:frames]
    pred, _ = rollout(sim, true, ep.poses[:frames], frames)
    ch = 1e3 * chamfer_curve(pred, true)
    jug_v = ep.mesh_of(container)[0]
    pt = poured_fraction(true, ep.poses[:frames, container], jug_v)
    pp = poured_fraction(pred, ep.poses[:frames, container], jug_v)
    late = slice(HISTORY + 1, frames)
    dt, dp = neighbour_density(true[late], radius), neighbour_density(pred[late], radius)
    row = {"frames": frames, "chamfer_mm": float(ch.mean()), "chamfer_last_mm": float(ch[-1]),
           "poured_gap": float(np.abs(pp - pt).max()),
           "poured": {str(f): [float(pp[f]), float(pt[f])] for f in REPORT + (frames - 1,) if f < frames},
           "motion_mm": {str(f): [1e3 * motion_in_container(x, ep.poses[:frames, container], jug_v, f) for x in (pred, true)]
                         for f in MOTION if f < frames},
           "density_gap": float(np.max(np.abs(dp - dt) / np.maximum(dt, 1e-9))) if len(dt) else float("nan")}
    if receiver is not None:
        v = ep.mesh_of(receiver)[0]
        lo, hi = v.min(0), v.max(0)

        def share(x):
            local = pose.apply_inverse(ep.poses[frames - 1, receiver], np.asarray(x, np.float64))
            return float(np.all((local >= lo) & (local <= hi), 1).mean())

        row["received"] = [share(pred[-1]), share(true[-1])]
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("data", type=Path, help="an episode file (fluidmanip generate)")
    ap.add_argument("--episodes", default="0,1", help="comma-separated positions in the file")
    ap.add_argument("--frames", type=int, default=200, help="frames rolled out from each episode's start")
    ap.add_argument("--container", default="jug", help="the object that pours")
    ap.add_argument("--receiver", default="cup", help="the object poured into (skipped where an episode has none)")
    ap.add_argument("--memory-smooth", default="checkpoint", choices=("checkpoint", "on", "off"),
                    help="the support memory's pair weighting: as trained, or switched on or off")
    ap.add_argument("--out", type=Path, default=None, help="JSON with every row")
    args = ap.parse_args(argv)
    try:
        episodes = [int(e) for e in args.episodes.split(",")]
    except ValueError:
        print(f"error: --episodes must be comma-separated integers, got {args.episodes!r}", file=sys.stderr)
        return 2
    for path, what in ((args.checkpoint, "checkpoint written by fluidmanip train"), (args.data, "episode file")):
        if not path.is_file():
            print(f"error: {path} does not exist; give a {what}", file=sys.stderr)
            return 2
    import torch

    torch.set_num_threads(1)
    from fluidmanip.checkpoint import simulator_from_checkpoint
    from fluidmanip.errors import FluidmanipError
    from fluidmanip.experiments.still import screen_episodes

    over = {} if args.memory_smooth == "checkpoint" else {"memory_smooth": args.memory_smooth == "on"}
    try:
        sim, ckpt = simulator_from_checkpoint(args.checkpoint, crossing_offset=0.0, floor_catch=True, **over)
        radius = 1.5 * float(ckpt.get("spacing") or sim.settings.r_liquid / 1.8)
        rows = []
        for name, ep, k in screen_episodes(sim, args.data, episodes, args.container):
            objects = [o.name for o in ep.objects]
            receiver = objects.index(args.receiver) if args.receiver in objects else None
            rows.append({"episode": name, **screen_episode(sim, ep, args.frames, k, receiver, radius)})
    except (FluidmanipError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.checkpoint} (memory smoothing: {args.memory_smooth}), {args.frames} frames, raw")
    print("| episode | Chamfer mean / last (mm) | poured gap | poured at " + ", ".join(str(f) for f in REPORT)
          + ", last: model / truth | motion in the container at " + ", ".join(str(f) for f in MOTION)
          + " (mm/frame): model / truth | density gap | received: model / truth |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        poured = ", ".join(f"{m:.2f}/{t:.2f}" for m, t in r["poured"].values())
        motion = ", ".join(f"{m:.2f}/{t:.2f}" for m, t in r["motion_mm"].values()) or "-"
        rec = "{:.2f} / {:.2f}".format(*r["received"]) if "received" in r else "-"
        print(f"| {r['episode']} | {r['chamfer_mm']:.1f} / {r['chamfer_last_mm']:.1f} | {r['poured_gap']:.2f} | {poured} | "
              f"{motion} | {100 * r['density_gap']:.0f} % | {rec} |")
    if args.out:
        from fluidmanip.files import write_text

        write_text(args.out, json.dumps({"checkpoint": str(args.checkpoint), "data": str(args.data),
                                         "memory_smooth": args.memory_smooth, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
