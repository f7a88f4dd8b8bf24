"""Ground-truth speed and accuracy: ms per 1/60 s frame and density error at ~1K and ~8K particles.

Runs a Vase-jug pour (the ``rotation`` family, pouring episode) at 6 mm spacing (~1K particles)
and 3 mm spacing (~8K), on the CPU and, when Warp sees one, on CUDA. Writes JSON and prints a
table. Usage::

    python benchmarks/groundtruth.py [--frames 120] [--out benchmarks/results/groundtruth.json]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from fluidmanip.groundtruth.params import PBFParams  # noqa: E402
from fluidmanip.groundtruth.solver import PBFSolver  # noqa: E402
from fluidmanip.scenes.catalog import generate_config  # noqa: E402
from fluidmanip.scenes.config import build_scene  # noqa: E402


def pouring_seed(spacing: float) -> int:
    """First episode index of the rotation family that pours into the cup."""
    for i in range(50):
        if generate_config("rotation", 0, i, spacing).info["pour"]:
            return i
    return 0


def run(spacing: float, device: str, frames: int, substeps: int | None) -> dict:
    params = PBFParams(spacing=spacing)
    cfg = generate_config("rotation", 0, pouring_seed(spacing), spacing)
    scene = build_scene(replace(cfg, frames=frames + 1), spacing, params.rest_separation)
    n = len(scene.particles)
    params = params.for_particle_count(n) if substeps is None else replace(params, substeps=substeps)
    solver = PBFSolver(params, device)
    state = solver.init(scene)
    state = solver.step(state, scene.poses[1])  # compile / warm up
    dens = []
    wp.synchronize()
    t0 = time.perf_counter()
    for t in range(2, frames + 1):
        state = solver.step(state, scene.poses[t])
        d = solver.densities()
        full = solver.counts.numpy() >= 20  # particles in the bulk, away from the free surface
        if full.any():
            dens.append(d[full])
    wp.synchronize()
    ms = 1000.0 * (time.perf_counter() - t0) / (frames - 1)
    alld = np.concatenate(dens) if dens else np.array([np.nan])
    return {
        "device": device,
        "spacing_m": spacing,
        "particles": n,
        "substeps": params.substeps,
        "iterations": params.iterations,
        "ms_per_frame": round(ms, 2),
        "density_mean": round(float(alld.mean()), 4),
        "density_p99": round(float(np.percentile(alld, 99)), 4),
        "frames": frames,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/groundtruth.json"))
    ap.add_argument("--sizes", type=float, nargs="*", default=[0.006, 0.003], help="lattice spacings (m)")
    args = ap.parse_args()
    devices = ["cpu"] + (["cuda"] if wp.get_cuda_device_count() > 0 else [])
    rows = [run(s, d, args.frames, None) for d in devices for s in args.sizes]
    result = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores", "note": "Warp CPU kernels run on one core",
              "rows": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, args.out)
    print(f"{'device':6s} {'spacing':>8s} {'N':>6s} {'sub x it':>8s} {'ms/frame':>9s} {'rho mean':>9s} {'rho p99':>8s}")
    for r in rows:
        print(f"{r['device']:6s} {r['spacing_m']:8.3f} {r['particles']:6d} {r['substeps']:>4d} x {r['iterations']:<2d} "
              f"{r['ms_per_frame']:9.1f} {r['density_mean']:9.4f} {r['density_p99']:8.4f}")


if __name__ == "__main__":
    main()
