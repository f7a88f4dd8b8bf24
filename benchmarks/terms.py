"""What holds a container's liquid in a learned step: each term's mean over the particles inside the container.

    python benchmarks/terms.py CHECKPOINT EPISODES.h5 [--rollout ROLLOUTS.h5] [--episode 0] [--frames 100,115] \\
        [--container jug] [--out T.json]

For each frame t (fluidmanip.experiments.terms): one raw step (no crossing projection, ``floor_catch`` on) from the
history ending at t, the ground truth's or, with ``--rollout`` (a ``fluidmanip rollout`` or ``model_table.py``
file of the same episodes), the rollout's own; gravity and the mean of the pair forces, the walls' push, drag and
hold, the acceleration lags, the linear skip and the whole ``a - g``, in mm / frame^2 in the container's frame.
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
    ap.add_argument("--rollout", type=Path, default=None, help="a rollout file whose predicted frames are the history")
    ap.add_argument("--episode", type=int, default=0, help="position of the episode in the file")
    ap.add_argument("--frames", default="100,115", help="comma-separated frames t (the step t -> t+1)")
    ap.add_argument("--container", default="jug", help="name of the object whose liquid is split")
    ap.add_argument("--out", type=Path, default=None, help="JSON with every row")
    args = ap.parse_args(argv)
    try:
        frames = [int(t) for t in args.frames.split(",")]
    except ValueError:
        print(f"error: --frames takes comma-separated integers; got {args.frames!r}", file=sys.stderr)
        return 2
    for path, what in ((args.checkpoint, "checkpoint (fluidmanip train)"), (args.data, "episode file (fluidmanip generate)"),
                       (args.rollout, "rollout file (fluidmanip rollout)")):
        if path is not None and not path.is_file():
            print(f"error: {path} does not exist; give a {what}", file=sys.stderr)
            return 2
    import h5py
    import torch

    torch.set_num_threads(1)
    from fluidmanip.checkpoint import simulator_from_checkpoint
    from fluidmanip.data import episodes as episode_format
    from fluidmanip.errors import FluidmanipError
    from fluidmanip.experiments.terms import term_means
    from fluidmanip.graph.build import HISTORY

    try:
        sim, _ = simulator_from_checkpoint(args.checkpoint, crossing_offset=0.0, floor_catch=True)
        with episode_format.EpisodeFile(args.data) as ef:
            names = episode_format.complete_episodes(ef.f)
            if not 0 <= args.episode < len(names):
                print(f"error: episode {args.episode} is out of range; {args.data} holds {len(names)}", file=sys.stderr)
                return 2
            name = names[args.episode]
            ep = ef.load(args.episode)
        objects = [o.name for o in ep.objects]
        if args.container not in objects:
            print(f"error: the episode has no object {args.container!r} (it has {objects}); pick one with --container",
                  file=sys.stderr)
            return 2
        k = objects.index(args.container)
        positions = ep.positions
        if args.rollout is not None:
            with h5py.File(args.rollout, "r") as f:
                if "episodes" not in f or name not in f["episodes"] or "predicted" not in f["episodes"][name]:
                    print(f"error: {args.rollout} has no predicted frames of episode {name}; roll that file out first",
                          file=sys.stderr)
                    return 2
                positions = f["episodes"][name]["predicted"][:]
        last = min(len(positions), len(ep.poses)) - 2
        if not frames or min(frames) < HISTORY or max(frames) > last:
            print(f"error: --frames must lie in {HISTORY} .. {last} (a full history and the next frame's poses); got {frames}",
                  file=sys.stderr)
            return 2
        sim.set_meshes([ep.mesh_of(q) for q in range(len(ep.objects))], [o.kinematic for o in ep.objects],
                       [o.plane for o in ep.objects])
        rows = []
        for t in frames:
            r = term_means(sim, positions[t - HISTORY:t + 1], ep.poses[t - HISTORY + 1:t + 2], k, ep.mesh_of(k)[0])
            rows.append({"frame": t, **r})
    except (FluidmanipError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print("| frame | particles | term | x | y | z (mm / frame^2, container frame) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        for key, v in r.items():
            if isinstance(v, list):
                print(f"| {r['frame']} | {r['particles']} | {key} | " + " | ".join(f"{1e3 * c:.2f}" for c in v) + " |")
    if args.out:
        from fluidmanip.files import write_text

        write_text(args.out, json.dumps({"checkpoint": str(args.checkpoint), "data": str(args.data),
                                         "rollout": str(args.rollout) if args.rollout else None, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
