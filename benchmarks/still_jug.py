"""A short raw rollout from the start of episodes: does the jug keep its liquid? Density, escape and height.

    python benchmarks/still_jug.py CHECKPOINT EPISODES.h5 [--episodes 0,1] [--frames 80] [--at 20,40,60,79] [--out S.json]

For each episode and reported frame (fluidmanip.experiments.still): the mean neighbour count within 1.5 spacings
(the ground truth keeps 12 at rest), the share of the liquid outside the jug's bounding box and the liquid's median
height in the jug's frame, for the raw network (no crossing projection, ``floor_catch`` on) and the ground truth.
Seconds per checkpoint: a screen for boiling, sagging and leaking before a whole-episode evaluation.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("data", type=Path, help="an episode file (fluidmanip generate)")
    ap.add_argument("--episodes", default="0,1", help="comma-separated positions in the file")
    ap.add_argument("--frames", type=int, default=80, help="frames rolled out from each episode's start")
    ap.add_argument("--at", default="20,40,60,79", help="comma-separated frames to report")
    ap.add_argument("--container", default="jug", help="name of the object whose liquid is followed")
    ap.add_argument("--out", type=Path, default=None, help="JSON with every row")
    args = ap.parse_args(argv)
    try:
        episodes = [int(e) for e in args.episodes.split(",")]
        at = [int(t) for t in args.at.split(",")]
    except ValueError:
        print(f"error: --episodes and --at take comma-separated integers; got {args.episodes!r}, {args.at!r}", file=sys.stderr)
        return 2
    for path, what in ((args.checkpoint, "checkpoint (fluidmanip train)"), (args.data, "episode file (fluidmanip generate)")):
        if not path.is_file():
            print(f"error: {path} does not exist; give a {what}", file=sys.stderr)
            return 2
    import torch

    torch.set_num_threads(1)
    from fluidmanip.checkpoint import simulator_from_checkpoint
    from fluidmanip.errors import FluidmanipError
    from fluidmanip.experiments.still import screen_episodes, still_rollout

    try:
        sim, ckpt = simulator_from_checkpoint(args.checkpoint, crossing_offset=0.0, floor_catch=True)
        radius = 1.5 * float(ckpt.get("spacing") or sim.settings.r_liquid / 1.8)
        rows = []
        for name, ep, k in screen_episodes(sim, args.data, episodes, args.container):
            for r in still_rollout(sim, ep.positions, ep.poses, k, ep.mesh_of(k)[0], args.frames, at, radius):
                rows.append({"episode": name, **r})
    except (FluidmanipError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("| episode | frame | neighbours: model / truth | outside the jug: model / truth | height (mm): model / truth |")
    print("|---|---|---|---|---|")
    for r in rows:
        m, t = r["model"], r["truth"]
        print(f"| {r['episode']} | {r['frame']} | {m['neighbours']:.1f} / {t['neighbours']:.1f} | "
              f"{m['outside']:.2f} / {t['outside']:.2f} | {1e3 * m['height']:.0f} / {1e3 * t['height']:.0f} |")
    if args.out:
        from fluidmanip.files import write_text

        write_text(args.out, json.dumps({"checkpoint": str(args.checkpoint), "data": str(args.data), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
