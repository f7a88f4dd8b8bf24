"""A learned model under a recorded jug motion: does it keep the liquid in the jug until the truth pours?

    python benchmarks/slow_tilt.py CHECKPOINT RUN_DIR [--at 60,100,160,200,260] [--projected] [--paths] [--out S.json]

``RUN_DIR`` is the output of ``fluidmanip control pour`` (its ``report.json`` names the target and the layout seed,
its ``controls.npz`` holds the jug poses flown and the ground truth's cup fill under them). The pour scene is set up
again (the same layout, liquid settled in the upright jug), the model rolls out open loop under the recorded jug
poses (raw unless ``--projected``), and for each frame of ``--at`` the share of the liquid inside the jug's
body-frame bounding box, inside the cup, and elsewhere is printed beside the truth's cup fill. A slow MPC tilt keeps
the liquid standing in a jug for a hundred frames and more, longer than any training episode: a model that leaks
there plans a pour that the truth overfills.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def leak_paths(x, jug_poses, vertices, faces, frame: int) -> dict:
    """How the liquid outside the jug at ``frame`` left it, from positions ``x`` ``[T, N, 3]`` (world) under
    ``jug_poses`` ``[T, 7]``, the jug's body-frame mesh ``vertices`` ``[V, 3]`` / ``faces`` ``[F, 3]``: ``left`` (particles
    outside its bounding box at ``frame``), ``through_solid`` (the share of those that were inside the jug's solid at
    some frame before they first left the box), ``exit_height_mm`` (10th / 50th / 90th percentile of the body-frame
    height where they left) and ``in_solid`` (the share of all particles inside the solid at ``frame``)."""
    import numpy as np

    from fluidmanip.geometry import pose as pose_math
    from fluidmanip.geometry.query import BodyMesh, signed_distances

    body = BodyMesh(np.asarray(vertices, np.float32), np.asarray(faces, np.int32))
    lo, hi = np.min(vertices, 0), np.max(vertices, 0)
    local = np.stack([pose_math.apply_inverse(np.asarray(jug_poses[t], np.float64)[None], np.asarray(x[t], np.float64))
                      for t in range(frame + 1)])
    solid = np.stack([signed_distances(body, local[t].astype(np.float32), 0.05) < 0 for t in range(frame + 1)])
    in_box = np.all((local >= lo) & (local <= hi), axis=2)
    left = np.nonzero(~in_box[frame])[0]
    first = np.argmax(~in_box[:, left], axis=0)  # the first frame each was outside
    through = [bool(solid[:f + 1, i].any()) for i, f in zip(left, first)]
    heights = local[first, left, 2] * 1e3
    return {"frame": frame, "left": int(len(left)), "through_solid": float(np.mean(through)) if len(left) else 0.0,
            "exit_height_mm": [float(v) for v in np.percentile(heights, [10, 50, 90])] if len(left) else [],
            "in_solid": float(solid[frame].mean())}


def replay(setup, jug_poses, at: list[int], truth_fill, paths: bool = False):
    """Rows ``{"frame", "in_jug", "in_cup", "elsewhere", "truth_fill"}`` of the learned model of ``setup`` (a
    :class:`fluidmanip.control.pour.PourSetup`) rolled out open loop under ``jug_poses`` ``[T, 7]``; with ``paths``,
    also :func:`leak_paths` at the last frame of ``at``."""
    import numpy as np

    from fluidmanip.control.mpc import open_loop
    from fluidmanip.geometry import pose as pose_math

    if not at or min(at) < 0 or max(at) >= len(jug_poses):
        raise ValueError(f"frames to report must lie in 0 .. {len(jug_poses) - 1}, got {at}")
    x = open_loop(setup.sim, setup.hist0, setup.scene.poses, setup.task.jug, jug_poses[:max(at) + 1])
    jug = setup.scene.objects[setup.task.jug]
    lo, hi = jug.vertices.min(0), jug.vertices.max(0)
    rows = []
    for t in at:
        local = pose_math.apply_inverse(np.asarray(jug_poses[t], np.float64)[None], x[t].astype(np.float64))
        in_jug = float(np.all((local >= lo) & (local <= hi), axis=1).mean())
        in_cup = float(np.mean(setup.in_cup_fn(x[t])))
        rows.append({"frame": t, "in_jug": in_jug, "in_cup": in_cup, "elsewhere": 1.0 - in_jug - in_cup,
                     "truth_fill": float(truth_fill[t])})
    if paths:
        return rows, leak_paths(x, jug_poses, jug.vertices, jug.faces, max(at))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("run", type=Path, help="a `fluidmanip control pour` output folder")
    ap.add_argument("--at", default="60,100,160,200,260", help="comma-separated frames to report")
    ap.add_argument("--projected", action="store_true", help="roll out with the crossing projection")
    ap.add_argument("--paths", action="store_true",
                    help="how the liquid outside the jug at the last --at frame left it (through the solid or not)")
    ap.add_argument("--out", type=Path, default=None, help="JSON with every row")
    args = ap.parse_args(argv)
    try:
        at = [int(t) for t in args.at.split(",")]
    except ValueError:
        print(f"error: --at takes comma-separated integers; got {args.at!r}", file=sys.stderr)
        return 2
    for path, what in ((args.checkpoint, "a checkpoint (fluidmanip train)"),
                       (args.run / "report.json", "a `fluidmanip control pour` output folder"),
                       (args.run / "controls.npz", "a `fluidmanip control pour` output folder")):
        if not path.is_file():
            print(f"error: {path} does not exist; give {what}", file=sys.stderr)
            return 2
    import numpy as np
    import torch

    torch.set_num_threads(1)
    from fluidmanip.control.pour import setup_pour
    from fluidmanip.errors import FluidmanipError

    report = json.loads((args.run / "report.json").read_text())
    controls = np.load(args.run / "controls.npz")
    jug_poses = controls["jug_poses"]
    try:
        setup = setup_pour(args.checkpoint, report["target"], len(jug_poses) - 1, report.get("scene_seed", 0),
                           project_crossings=args.projected)
        rows = replay(setup, jug_poses, at, controls["fill_ground_truth"], paths=args.paths)
        rows, paths = rows if args.paths else (rows, None)
    except (FluidmanipError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.checkpoint} under the jug motion of {args.run} ({'projected' if args.projected else 'raw'})")
    print("| frame | in the jug | in the cup | elsewhere | truth: cup fill |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['frame']} | {r['in_jug']:.3f} | {r['in_cup']:.3f} | {r['elsewhere']:.3f} | {r['truth_fill']:.3f} |")
    if paths is not None:
        h = paths["exit_height_mm"]
        print(f"frame {paths['frame']}: {paths['left']} particles outside the jug, {paths['through_solid']:.0%} of them "
              f"passed through its solid; left at heights {', '.join(f'{v:.0f}' for v in h) or '-'} mm (10/50/90 %); "
              f"{paths['in_solid']:.1%} of the liquid is inside the solid")
    if args.out:
        from fluidmanip.files import write_text

        write_text(args.out, json.dumps({"checkpoint": str(args.checkpoint), "run": str(args.run),
                                         "projected": args.projected, "rows": rows, "paths": paths}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
