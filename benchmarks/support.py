"""Teacher-forced support against gravity of a checkpoint, near walls, in the jug's interior and outside it.

    python benchmarks/support.py CHECKPOINT EPISODES.h5 [--episodes 0,1] [--windows 20-60,90-120] [--out S.json]

For each episode and window of frames, per group of particles (fluidmanip.experiments.support): how many, the gain
of the predicted acceleration minus gravity on the true one (1: right; below 1: the group sinks or is held
short), and the RMS error against the true magnitude (mm / frame^2). Raw network (no crossing projection),
``floor_catch`` on as in the recipe's evaluations.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def _windows(text: str) -> list[tuple[int, int]]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.append((int(a), int(b or a)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("data", type=Path, help="an episode file (fluidmanip generate)")
    ap.add_argument("--episodes", default="0", help="comma-separated positions in the file")
    ap.add_argument("--windows", default="20-60,90-120", help="comma-separated frame windows FIRST-LAST")
    ap.add_argument("--out", type=Path, default=None, help="JSON with every row")
    args = ap.parse_args(argv)
    try:
        windows = _windows(args.windows)
        episodes = [int(e) for e in args.episodes.split(",")]
    except ValueError:
        print(f"error: --windows takes FIRST-LAST,... and --episodes integers; got {args.windows!r}, {args.episodes!r}",
              file=sys.stderr)
        return 2
    for path, what in ((args.checkpoint, "checkpoint (fluidmanip train)"), (args.data, "episode file (fluidmanip generate)")):
        if not path.is_file():
            print(f"error: {path} does not exist; give a {what}", file=sys.stderr)
            return 2
    from fluidmanip.checkpoint import simulator_from_checkpoint
    from fluidmanip.data import episodes as episode_format
    from fluidmanip.errors import FluidmanipError
    from fluidmanip.experiments.support import GROUPS, support_split

    try:
        sim, _ = simulator_from_checkpoint(args.checkpoint, crossing_offset=0.0, floor_catch=True)
        rows = []
        with episode_format.EpisodeFile(args.data) as ef:
            names = episode_format.complete_episodes(ef.f)
            for e in episodes:
                if not 0 <= e < len(names):
                    print(f"error: episode {e} is out of range; {args.data} holds {len(names)}", file=sys.stderr)
                    return 2
                ep = ef.load(names[e])
                sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects],
                               [o.plane for o in ep.objects])
                kin = [k for k, o in enumerate(ep.objects) if o.kinematic]
                if not kin:
                    print(f"error: episode {names[e]} has no moving container", file=sys.stderr)
                    return 2
                for a, b in windows:
                    res = support_split(sim, ep.positions, ep.poses, kin[0], ep.mesh_of(kin[0])[0], list(range(a, b + 1)))
                    rows.append({"episode": names[e], "frames": [a, b], "groups": res})
    except (FluidmanipError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"| episode | frames | {' | '.join(f'{g}: particles / gain / error of true (mm/f^2)' for g in GROUPS)} |")
    print("|---|---|" + "---|" * len(GROUPS))
    for r in rows:
        cells = [f"{c['particles']:.0f} / {c['gain']:.2f} / {1e3 * c['rms_error']:.2f} of {1e3 * c['rms_true']:.2f}"
                 if c["particles"] > 0 else "-" for c in (r["groups"][g] for g in GROUPS)]
        print(f"| {r['episode']} | {r['frames'][0]}-{r['frames'][1]} | {' | '.join(cells)} |")
    if args.out:
        from fluidmanip.files import write_text

        write_text(args.out, json.dumps({"checkpoint": str(args.checkpoint), "data": str(args.data), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
