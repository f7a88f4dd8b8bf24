"""Learned-simulator step time, split into graph building and network, and peak memory.

For the Full and Ablated models on the stirring scene (pot + stick + floor) with 1K to 16K
particles (the lattice spacing shrinks to fit more particles into the pot; radii scale with it).
Each configuration runs in its own process so that peak memory (max RSS on the CPU, max allocated
on CUDA) belongs to it alone. Also measures the split first layer of the edge MLPs against the
concatenated form. Writes JSON and prints a table::

    python benchmarks/step.py [--sizes 1000 2000 4000 8000 16000] [--latent 128 --steps 10] [--device cpu]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402


def measure(model_name: str, particles: int, latent: int, steps: int, device: str, repeats: int, split: bool) -> dict:
    import resource

    import numpy as np
    import torch

    from fluidmanip.graph.build import HISTORY
    from fluidmanip.models.registry import build_model, get_variant
    from fluidmanip.scenes.catalog import generate_config
    from fluidmanip.scenes.config import build_scene
    from fluidmanip.simulator import GraphSettings, LearnedSimulator

    spacing = 0.006 * (1700.0 / particles) ** (1.0 / 3.0)
    cfg = generate_config("stirring", 0, 0, 0.006)
    cfg = cfg.__class__(**{**cfg.__dict__, "liquid": (cfg.liquid[0].__class__("pot", particles),), "frames": HISTORY + 2 + repeats})
    scene = build_scene(cfg, spacing, 0.5 * spacing)
    graph = get_variant(model_name).graph
    settings = GraphSettings(1.5 * spacing, 2.4 * spacing, mesh_nodes=graph.get("mesh_nodes", True))
    model = build_model(model_name, latent=latent, steps=steps, split_first_layer=split).to(device).eval()
    sim = LearnedSimulator(model, settings, device)
    sim.init(scene)
    x = torch.as_tensor(scene.particles, device=device)
    u = torch.as_tensor(scene.poses, dtype=torch.float32, device=device)
    state = sim.init_from(x.expand(HISTORY + 1, *x.shape), u[:HISTORY])
    from fluidmanip.graph.build import build_graph

    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    if device.startswith("cuda"):
        torch.cuda.reset_peak_memory_stats()
    t_graph, t_net = [], []
    edges = {}
    with torch.no_grad():
        for r in range(repeats + 1):
            poses = torch.cat([state.pose_history, u[HISTORY + r][None]], 0)
            sync()
            t0 = time.perf_counter()
            g = build_graph(state.history, poses, sim.meshes, settings.r_liquid, settings.r_object, settings.mesh_nodes)
            sync()
            t1 = time.perf_counter()
            model(g)
            sync()
            t2 = time.perf_counter()
            if r:  # the first repeat compiles kernels and warms caches
                t_graph.append(t1 - t0)
                t_net.append(t2 - t1)
            edges = {k: int(v[0].shape[0]) for k, v in g.edges.items()}
            nodes = {k: int(v.shape[0]) for k, v in g.nodes.items()}
    peak = (torch.cuda.max_memory_allocated() / 2**20 if device.startswith("cuda")
            else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    return {"model": model_name, "particles": particles, "latent": latent, "steps": steps, "device": device, "split_first_layer": split,
            "graph_ms": 1000 * float(np.median(t_graph)), "network_ms": 1000 * float(np.median(t_net)),
            "total_ms": 1000 * float(np.median(np.add(t_graph, t_net))), "peak_mb": round(peak, 1), "nodes": nodes, "edges": edges}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 2000, 4000, 8000, 16000])
    ap.add_argument("--models", nargs="*", default=["full", "ablated"])
    ap.add_argument("--latent", type=int, default=128)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/step.json"))
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:  # child process: one configuration
        m, n, split = args.one.split(",")
        print(json.dumps(measure(m, int(n), args.latent, args.steps, args.device, args.repeats, split == "1")))
        return
    jobs = [(m, n, 1) for m in args.models for n in args.sizes] + [("full", args.sizes[0], 0)]
    rows = []
    for m, n, split in jobs:
        cmd = [sys.executable, __file__, "--one", f"{m},{n},{split}", "--latent", str(args.latent), "--steps", str(args.steps),
               "--repeats", str(args.repeats), "--device", args.device]
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            print(out.stderr[-2000:], file=sys.stderr)
            raise SystemExit(f"configuration {m} {n} failed")
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    result = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores", "torch_threads": "default",
              "rows": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, args.out)
    print(f"{'model':8s} {'N':>6s} {'split':>5s} {'graph ms':>9s} {'net ms':>9s} {'total ms':>9s} {'peak MB':>8s} {'ll edges':>9s}")
    for r in rows:
        print(f"{r['model']:8s} {r['particles']:6d} {str(r['split_first_layer']):>5s} {r['graph_ms']:9.1f} {r['network_ms']:9.1f} "
              f"{r['total_ms']:9.1f} {r['peak_mb']:8.0f} {r['edges']['ll']:9d}")


if __name__ == "__main__":
    main()
