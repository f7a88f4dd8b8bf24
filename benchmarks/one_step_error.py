"""Where a checkpoint's one-step error sits: teacher-forced on a recorded episode, every ``--every`` frames.

    python benchmarks/one_step_error.py results/recipe/checkpoints/drift.pt data/rotation-test.h5 [--episode 0] \\
        [--every 15] [--out benchmarks/results/one_step_drift.json]

Per sampled frame t, the network sees the recorded frames t-5 .. t and predicts the acceleration
``x[t+1] - 2 x[t] + x[t-1]`` (mm / frame²). Split into particles with a liquid–object edge ("wall") and the
rest ("interior"), it prints the RMS error against the RMS of the part the network must supply (the true
acceleration minus the given gravity), and the error of the whole liquid's mean acceleration: a bias that
moves all of the liquid together. The raw network is used (no crossing projection).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from fluidmanip.checkpoint import simulator_from_checkpoint  # noqa: E402
from fluidmanip.data.episodes import EpisodeFile  # noqa: E402
from fluidmanip.files import write_json  # noqa: E402
from fluidmanip.graph.build import HISTORY  # noqa: E402
from fluidmanip.simulator import gravity_tensor, make_graph  # noqa: E402


def _rms(x: torch.Tensor) -> float:
    return float((x**2).mean().sqrt()) if x.numel() else float("nan")


def one_step_errors(checkpoint: str, data: str, episode: int = 0, every: int = 15) -> list[dict]:
    """Rows per sampled frame: ``frame``, ``wall_share`` and RMS errors / targets in mm / frame²."""
    sim, _ = simulator_from_checkpoint(checkpoint, crossing_offset=0.0)
    with EpisodeFile(data) as ef:
        ep = ef.load(episode)
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects],
                   [o.plane for o in ep.objects])
    x = torch.as_tensor(ep.positions, dtype=sim.dtype)
    u = torch.as_tensor(ep.poses, dtype=sim.dtype)
    g = gravity_tensor(sim.settings, x)
    g = torch.zeros(3, dtype=sim.dtype) if g is None else g
    rows = []
    with torch.no_grad():
        for t in range(HISTORY, x.shape[0] - 1, every):
            graph = make_graph(sim.settings, x[t - HISTORY:t + 1], u[t - HISTORY + 1:t + 2], sim.meshes)
            pred = sim.model.target.inverse(sim.model(graph)) + g
            true = x[t + 1] - 2 * x[t] + x[t - 1]
            wall = torch.zeros(x.shape[1], dtype=torch.bool)
            wall[graph.edges["ol"][0]] = True
            err, need = (pred - true).norm(dim=1), (true - g).norm(dim=1)
            rows.append({"frame": t, "wall_share": float(wall.float().mean()),
                         "wall_error": 1e3 * _rms(err[wall]), "wall_target": 1e3 * _rms(need[wall]),
                         "interior_error": 1e3 * _rms(err[~wall]), "interior_target": 1e3 * _rms(need[~wall]),
                         "mean_error": 1e3 * float((pred - true).mean(0).norm()),
                         "mean_target": 1e3 * float((true - g).mean(0).norm())})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("data")
    ap.add_argument("--episode", type=int, default=0)
    ap.add_argument("--every", type=int, default=15)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = one_step_errors(args.checkpoint, args.data, args.episode, args.every)
    print("| frame | wall share | wall error / target | interior error / target | mean error / target |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['frame']} | {100 * r['wall_share']:.0f} % | {r['wall_error']:.3f} / {r['wall_target']:.3f} | "
              f"{r['interior_error']:.3f} / {r['interior_target']:.3f} | {r['mean_error']:.3f} / {r['mean_target']:.3f} |")
    print("(mm / frame²)")
    if args.out:
        write_json(args.out, {"checkpoint": args.checkpoint, "data": args.data, "episode": args.episode, "rows": rows})


if __name__ == "__main__":
    np.seterr(invalid="ignore")
    main()
