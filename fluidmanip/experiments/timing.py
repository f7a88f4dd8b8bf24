"""Time per learned step (graph building and network) and peak memory, for any registered model.

Used by ``fluidmanip benchmark step`` and ``benchmarks/step.py``. Each configuration runs in a
fresh process so that its peak memory (max RSS on the CPU, max allocated on CUDA) is its own.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time


def measure(model_name: str, particles: int, latent: int, steps: int, device: str, repeats: int, split: bool = True,
            scene: str = "stirring") -> dict:
    """One configuration in this process: median ms of graph building and of the network over ``repeats`` steps."""
    import resource

    import numpy as np
    import torch

    from fluidmanip.graph.build import HISTORY
    from fluidmanip.models.registry import build_model, get_variant
    from fluidmanip.scenes.families import generate_config
    from fluidmanip.scenes.scene_config import FillConfig, build_scene
    from fluidmanip.simulator import GraphSettings, LearnedSimulator, make_graph

    # A finer lattice fits more particles into the same pot; the radii scale with the spacing.
    spacing = 0.006 * (1700.0 / particles) ** (1.0 / 3.0) if scene == "stirring" else 0.006
    cfg = generate_config(scene, 0, 0, 0.006)
    container = cfg.liquid[0].container
    cfg = cfg.__class__(**{**cfg.__dict__, "liquid": (FillConfig(container, particles),), "frames": HISTORY + 2 + repeats})
    sc = build_scene(cfg, spacing, 0.5 * spacing)
    settings = GraphSettings(1.5 * spacing, 2.4 * spacing, **get_variant(model_name).graph)
    model = build_model(model_name, latent=latent, steps=steps, split_first_layer=split).to(device).eval()
    sim = LearnedSimulator(model, settings, device)
    sim.set_meshes([(o.vertices, o.faces) for o in sc.objects], [o.kinematic for o in sc.objects], [o.plane for o in sc.objects])
    x = torch.as_tensor(sc.particles, device=device)
    u = torch.as_tensor(sc.poses, dtype=torch.float32, device=device)
    hist = x.expand(HISTORY + 1, *x.shape)
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    if device.startswith("cuda"):
        torch.cuda.reset_peak_memory_stats()
    t_graph, t_net = [], []
    with torch.no_grad():
        for r in range(repeats + 1):
            sync()
            t0 = time.perf_counter()
            g = make_graph(settings, hist, u[r:r + HISTORY + 1], sim.meshes)
            sync()
            t1 = time.perf_counter()
            model(g)
            sync()
            t2 = time.perf_counter()
            if r:  # the first repeat compiles kernels and warms caches
                t_graph.append(t1 - t0)
                t_net.append(t2 - t1)
    peak = (torch.cuda.max_memory_allocated() / 2**20 if device.startswith("cuda")
            else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    return {"model": model_name, "particles": len(sc.particles), "latent": latent, "steps": steps, "device": device,
            "split_first_layer": split, "graph_ms": 1000 * float(np.median(t_graph)), "network_ms": 1000 * float(np.median(t_net)),
            "total_ms": 1000 * float(np.median(np.add(t_graph, t_net))), "peak_mb": round(peak, 1),
            "nodes": {k: int(v.shape[0]) for k, v in g.nodes.items()}, "edges": {k: int(v[0].shape[0]) for k, v in g.edges.items()}}


def run_in_subprocess(model: str, particles: int, latent: int, steps: int, device: str, repeats: int, split: bool = True) -> dict:
    code = ("import json, sys; from fluidmanip.experiments.timing import measure; "
            f"print(json.dumps(measure({model!r}, {particles}, {latent}, {steps}, {device!r}, {repeats}, {split})))")
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise RuntimeError(f"timing {model} at {particles} particles failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def benchmark(models: list[str], sizes: list[int], latent: int, steps: int, device: str, repeats: int,
              compare_split: bool = True) -> dict:
    rows = [run_in_subprocess(m, n, latent, steps, device, repeats) for m in models for n in sizes]
    if compare_split:
        rows.append(run_in_subprocess(models[0], sizes[0], latent, steps, device, repeats, split=False))
    full = {r["particles"]: r["total_ms"] for r in rows if r["model"] == "full" and r["split_first_layer"]}
    for r in rows:
        r["ratio_to_full"] = round(r["total_ms"] / full[r["particles"]], 3) if r["particles"] in full else None
    return {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores", "device": device,
            "latent": latent, "processor_steps": steps, "rows": rows}


def table(result: dict) -> str:
    lines = [f"machine: {result['machine']}, device {result['device']}, {result['processor_steps']} x {result['latent']} processor",
             f"{'model':9s} {'N':>6s} {'split':>5s} {'graph ms':>9s} {'net ms':>9s} {'total ms':>9s} {'x full':>7s} {'peak MB':>8s}"]
    for r in result["rows"]:
        ratio = f"{r['ratio_to_full']:.2f}" if r.get("ratio_to_full") is not None else "-"
        lines.append(f"{r['model']:9s} {r['particles']:6d} {str(r['split_first_layer']):>5s} {r['graph_ms']:9.1f} {r['network_ms']:9.1f} "
                     f"{r['total_ms']:9.1f} {ratio:>7s} {r['peak_mb']:8.0f}")
    return "\n".join(lines)
