"""Training throughput: windows per second and where a gradient step's time goes.

For each model size, runs ``--steps`` gradient steps of the training loop's own pieces on windows of
an episode file and times each stage: data (window and noise), graph building, forward, backward
and the optimizer. Writes JSON and prints a table. Usage::

    python benchmarks/train_step.py data/rotation-train.h5 [--steps 20] [--sizes 4x48 10x128] [--device cpu] [--before]

``--before`` also times, in the same run and on the same windows, the earlier code path of the edge
MLPs' gathers (``x[idx]``, whose backward is an accumulating ``index_put``) beside today's
(``index_select``), so the two are compared side by side on one machine.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from fluidmanip.data.statistics import fit_normalizers  # noqa: E402
from fluidmanip.data.windows import EpisodeSet  # noqa: E402
from fluidmanip.files import write_json  # noqa: E402
from fluidmanip.graph.build import batch_graphs  # noqa: E402
from fluidmanip.models import mlp as MLP  # noqa: E402
from fluidmanip.models.registry import build_model  # noqa: E402
from fluidmanip.simulator import gravity_tensor, make_graph, prepare_meshes  # noqa: E402
from fluidmanip.training.train_config import TrainConfig  # noqa: E402
from fluidmanip.training.train import model_args_for, sample_window, settings_for, unrolled_inputs  # noqa: E402

STAGES = ("data", "graph", "forward", "backward", "optimizer")


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def run(cfg: TrainConfig, episodes: EpisodeSet, steps: int, device: torch.device) -> dict:
    settings = settings_for(cfg, episodes.spacing, episodes.gravity_frame)
    episodes.meshes = [prepare_meshes(settings, m) for m in episodes.meshes]
    torch.manual_seed(0)
    model = build_model(cfg.model, **model_args_for(cfg, settings)).to(device)
    noise = cfg.noise * episodes.spacing
    fit_normalizers(model, episodes, lambda x, u, m: make_graph(settings, x, u, m), noise, 10, 0, target_shift=settings.gravity)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    rng = np.random.default_rng(0)
    gen = torch.Generator().manual_seed(0)
    times = {k: 0.0 for k in STAGES}
    nodes = edges = 0
    for step in range(steps + 2):  # two warm-up steps
        t = {k: 0.0 for k in STAGES}
        t0 = time.perf_counter()
        wins = [sample_window(episodes, rng, cfg.pushforward) for _ in range(cfg.batch_size)]
        inputs = [unrolled_inputs(model, episodes, settings, i, f, u, noise, gen) + (episodes.meshes[i],) for i, f, u in wins]
        _sync(device)
        t1 = time.perf_counter()
        g = batch_graphs([make_graph(settings, x, p, m) for x, p, _, m in inputs])
        grav = gravity_tensor(settings, inputs[0][2])
        target = torch.cat([a if grav is None else a - grav for _, _, a, _ in inputs])
        _sync(device)
        t2 = time.perf_counter()
        loss = torch.mean((model(g) - model.target(target)) ** 2)
        _sync(device)
        t3 = time.perf_counter()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        _sync(device)
        t4 = time.perf_counter()
        opt.step()
        _sync(device)
        t5 = time.perf_counter()
        if step >= 2:
            for k, dt in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
                times[k] += dt
            nodes += g.num_liquid
            edges += sum(e[0].numel() for e in g.edges.values())
    total = sum(times.values())
    return {"model": cfg.model, "code": "before" if MLP.EdgeMLP.gather == "index" else "after", "latent": cfg.latent, "blocks": cfg.processor_steps, "batch": cfg.batch_size,
            "pushforward": cfg.pushforward, "invariant": cfg.invariant_features, "device": str(device),
            "windows_per_s": round(steps * cfg.batch_size / total, 3), "ms_per_step": round(1000 * total / steps, 1),
            "share": {k: round(v / total, 3) for k, v in times.items()},
            "liquid_nodes_per_step": nodes // steps, "edges_per_step": edges // steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path, help="an episode file (fluidmanip generate)")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--sizes", nargs="*", default=["4x48", "5x64", "10x128"], help="BLOCKSxWIDTH")
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--set", action="append", default=[], help="extra TrainConfig fields, KEY=VALUE (YAML value)")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--before", action="store_true", help="also time the earlier gather code path (x[idx]) side by side")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/train_step.json"))
    args = ap.parse_args()
    import yaml

    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    extra = {k: yaml.safe_load(v) for k, v in (s.split("=", 1) for s in args.set)}
    rows = []
    for size in args.sizes:
        blocks, width = (int(v) for v in size.split("x"))
        cfg = TrainConfig(train=(str(args.data),), latent=width, processor_steps=blocks, batch_size=args.batch, **extra)
        for gather in (("index", "select") if args.before else ("select",)):
            MLP.EdgeMLP.gather = gather
            episodes = EpisodeSet([args.data], device, max_episodes=4)
            rows.append(run(cfg, episodes, args.steps, device))
        MLP.EdgeMLP.gather = "select"
    result = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores", "threads": args.threads,
              "data": str(args.data), "rows": rows}
    write_json(args.out, result, indent=2)
    print(f"{'model':6s} {'code':6s} {'size':>7s} {'batch':>5s} {'windows/s':>9s} {'ms/step':>8s}  " + " ".join(f"{k:>9s}" for k in STAGES))
    for r in rows:
        print(f"{r['model']:6s} {r['code']:6s} {r['blocks']:>3d}x{r['latent']:<3d} {r['batch']:5d} {r['windows_per_s']:9.2f} {r['ms_per_step']:8.0f}  "
              + " ".join(f"{100 * r['share'][k]:8.0f}%" for k in STAGES))


if __name__ == "__main__":
    main()
