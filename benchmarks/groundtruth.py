"""Ground-truth speed, accuracy and validation against laws and experiments.

Speed: a Vase-jug pour (the ``rotation`` family, pouring episode) at 6 mm spacing (~1K particles)
and 3 mm spacing (~8K), on the CPU and, when Warp sees one, on CUDA: ms per 1/60 s frame and the
bulk density error. Validation (:mod:`fluidmanip.groundtruth.validation`): the dam break against
Martin & Moyce (1952), the incline against the friction law at 4 and 8 substeps, the orifice
against Torricelli, hydrostatic rest, the start of generated episodes and a spill on a floor.
Writes JSON (and the dam-break curve as PNG) and prints tables. Usage::

    python benchmarks/groundtruth.py [--frames 120] [--skip-speed] [--skip-validation] [--edge-rays 64]

``--probe SETTING ...`` runs only the orifice (6 spacings) and the rest box for each solver setting, a comma-separated
list of ``PBFParams`` fields (``substeps=24,iterations=1,xsph=0.05``; an empty string is the defaults), with the rest
box's jitter split into walls, free surface and bulk, and the orifice's wall-clock time::

    python benchmarks/groundtruth.py --probe "" substeps=8 substeps=8,xsph=0.05 substeps=24,iterations=1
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
from fluidmanip.scenes.families import generate_config  # noqa: E402
from fluidmanip.scenes.scene_config import build_scene  # noqa: E402


def pouring_seed(spacing: float) -> int:
    """First episode index of the rotation family that pours into the cup."""
    for i in range(50):
        if generate_config("rotation", 0, i, spacing).info["pour"]:
            return i
    return 0


def run(spacing: float, device: str, frames: int, substeps: int | None, edge_rays: int = 0) -> dict:
    params = PBFParams(spacing=spacing, edge_rays=edge_rays)
    cfg = generate_config("rotation", 0, pouring_seed(spacing), spacing)
    scene = build_scene(replace(cfg, frames=frames + 1), spacing, params.rest_separation)
    n = len(scene.particles)
    params = params.for_particle_count(n) if substeps is None else replace(params, substeps=substeps)
    solver = PBFSolver(params, device)
    state = solver.init(scene)
    state = solver.step(state, scene.poses[1])  # compile / warm up
    dens = []
    stepping = 0.0
    for t in range(2, frames + 1):
        wp.synchronize()
        t0 = time.perf_counter()
        state = solver.step(state, scene.poses[t])
        wp.synchronize()
        stepping += time.perf_counter() - t0
        d = solver.densities()  # of the returned positions; not timed
        full = solver.counts.numpy() >= 20  # particles in the bulk, away from the free surface
        if full.any():
            dens.append(d[full])
    ms = 1000.0 * stepping / (frames - 1)
    alld = np.concatenate(dens) if dens else np.array([np.nan])
    return {
        "device": device,
        "spacing_m": spacing,
        "particles": n,
        "substeps": params.substeps,
        "iterations": params.iterations,
        "edge_rays": params.edge_rays,
        "ms_per_frame": round(ms, 2),
        "density_mean": round(float(alld.mean()), 4),
        "density_p99": round(float(np.percentile(alld, 99)), 4),
        "frames": frames,
    }


def _write(path: Path, result: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, path)


def validate(out: Path, orifice_holes: list[int], edge_rays: int = 0) -> None:
    from fluidmanip.groundtruth import validation

    base = PBFParams(edge_rays=edge_rays)
    t0 = time.perf_counter()
    dam = validation.dam_break(replace(base, spacing=0.005))
    incl = [validation.incline(replace(base, substeps=s)) for s in (4, 8)]
    orif = [validation.orifice(base, hole=h) for h in orifice_holes]
    rest = validation.rest(base)
    start = (validation.episode_start(base, "rotation", episodes=(0, 1))
             + validation.episode_start(base, "wine_beaker", episodes=(0,)))
    film = validation.floor_film(base)
    result = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores", "solver": base.__dict__,
              "dam_break": dam, "incline": incl, "orifice": orif, "rest": rest, "episode_start": start, "floor_film": film,
              "seconds": round(time.perf_counter() - t0, 1)}
    _write(out, result)
    print("dam break (a = %.3f m, %d particles): Z / Z_Martin-Moyce at T =" % (dam["a"], dam["particles"]))
    print("  " + "  ".join(f"{t:.2f}" for t in dam["experiment_T"]))
    print("  " + "  ".join(f"{r:.2f}" for r in dam["ratio"]), f"  (max deviation {max(abs(r - 1) for r in dam['ratio']):.3f})")
    for r in incl:
        print(f"incline 30 deg, {r['substeps']} substeps: speed after 1 s {r['speed']:.3f} m/s, law {r['law']:.3f}")
    for r in orif:
        print(f"orifice {r['hole_spacings']} spacings: Cd {r['Cd']:.2f} (sharp 0.61)  Cv {r['Cv']:.2f} (0.97; core {r['Cv_core']:.2f}, outer {r['Cv_outer']:.2f})  head {r['head_m'] * 1000:.0f} mm")
    print(f"rest: density mean {rest['density_mean']:.4f} p99 {rest['density_p99']:.4f}, jitter {rest['jitter']:.2f} m/s^2")
    for r in start:
        print(f"start {r['family']} episode {r['episode']}: sinks {r['drop_mm']:.2f} mm in 1 s, jitter first 10 frames "
              f"{r['jitter_first10']:.2f} m/s^2 = {r['jitter_ratio']:.2f} x its rest level")
    print(f"floor spill ({film['particles']}): RMS radius {film['radius_1s'] * 100:.1f} cm at 1 s, {film['radius_end'] * 100:.1f} cm at 2 s, "
          f"monolayer {film['monolayer']:.2f}, frozen {film['frozen']:.2f}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(dam["T"], dam["Z"], label="fluidmanip PBF (5 mm)")
    ax.plot(dam["experiment_T"], dam["experiment_Z"], "o", label="Martin & Moyce 1952")
    ax.set_xlabel("T = t sqrt(2g/a)")
    ax.set_ylabel("Z = x / a")
    ax.set_xlim(0, 5.5)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out.with_name("dam_break.png"), dpi=110)


def parse_setting(text: str) -> PBFParams:
    """``"substeps=24,xsph=0.05"`` -> the default ``PBFParams`` with those fields replaced; values are read and
    checked as the configs' are (:mod:`fluidmanip.typed_config`), and bad input exits with one line."""
    from dataclasses import fields

    from fluidmanip.errors import ConfigError
    from fluidmanip.typed_config import from_dict, parse_overrides

    kinds = {f.name: str(f.type) for f in fields(PBFParams)}
    items = [item for item in text.split(",") if item]
    for item in items:
        key, sep, _ = item.partition("=")
        if not sep or key not in kinds:
            raise SystemExit(f"--probe: {item!r} is not FIELD=VALUE with a PBFParams field ({', '.join(kinds)})")
        if kinds[key] not in ("bool", "int", "float"):
            raise SystemExit(f"--probe: {key} is a {kinds[key]} field; only int, float and bool fields can be set here")
    try:
        return from_dict(PBFParams, parse_overrides(items), where="--probe")
    except ConfigError as exc:
        raise SystemExit(str(exc)) from None


def probe(settings: list[str], out: Path) -> None:
    from fluidmanip.groundtruth import validation

    rows = []
    for text in settings:
        params = parse_setting(text)
        t0 = time.perf_counter()
        o = validation.orifice(params, hole=6)
        seconds = time.perf_counter() - t0
        r = validation.rest(params)
        rows.append({"setting": text or "defaults", "substeps": params.substeps, "iterations": params.iterations,
                     "Cv": o["Cv"], "Cv_core": o["Cv_core"], "Cd": o["Cd"], "orifice_seconds": seconds,
                     "density_mean": r["density_mean"], "jitter": r["jitter"], "jitter_walls": r["jitter_walls"],
                     "jitter_surface": r["jitter_surface"], "jitter_bulk": r["jitter_bulk"]})
    _write(out, {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores", "rows": rows})
    print(f"{'setting':34s} {'Cv':>6s} {'core':>6s} {'Cd':>6s} {'orifice s':>9s} {'rest jitter':>11s} {'walls':>6s} {'surface':>7s} {'bulk':>6s}")
    for r in rows:
        print(f"{r['setting']:34s} {r['Cv']:6.3f} {r['Cv_core']:6.3f} {r['Cd']:6.3f} {r['orifice_seconds']:9.1f} "
              f"{r['jitter']:11.2f} {r['jitter_walls']:6.2f} {r['jitter_surface']:7.2f} {r['jitter_bulk']:6.2f}")


def orifice_resolution(holes: list[int], out: Path) -> None:
    """The orifice at the default settings, the hole ``holes`` spacings wide (the tank 12 spacings wider than twice the
    hole, at least 24): with the liquid's viscosity negligible (Re ~ 5e4) Torricelli's Cv does not depend on the hole's
    size, so what changes with the width in spacings is the discretization's loss."""
    from fluidmanip.groundtruth import validation

    base = PBFParams()
    rows = []
    for h in holes:
        t0 = time.perf_counter()
        tank = max(24, 2 * h + 12)
        r = validation.orifice(base, hole=h, tank=tank)
        r["tank_spacings"] = tank
        r["seconds"] = round(time.perf_counter() - t0, 1)
        rows.append(r)
    _write(out, {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores", "solver": base.__dict__,
                 "rows": rows})
    print(f"{'hole':>4s} {'tank':>4s} {'Cv':>6s} {'core':>6s} {'outer':>6s} {'Cd':>6s} {'head mm':>7s}")
    for r in rows:
        print(f"{r['hole_spacings']:4d} {r['tank_spacings']:4d} {r['Cv']:6.3f} {r['Cv_core']:6.3f} {r['Cv_outer']:6.3f} "
              f"{r['Cd']:6.3f} {r['head_m'] * 1000:7.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/groundtruth.json"))
    ap.add_argument("--validation-out", type=Path, default=Path("benchmarks/results/groundtruth_validation.json"))
    ap.add_argument("--sizes", type=float, nargs="*", default=[0.006, 0.003], help="lattice spacings (m)")
    ap.add_argument("--orifice-holes", type=int, nargs="*", default=[3, 4, 6], help="orifice widths in spacings")
    ap.add_argument("--edge-rays", type=int, default=0, help="the solver's edge_rays (0: the tangent half-space wall density)")
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--skip-validation", action="store_true")
    ap.add_argument("--probe", nargs="+", metavar="SETTING", help="only the orifice and rest figures of these solver settings")
    ap.add_argument("--probe-out", type=Path, default=Path("benchmarks/results/groundtruth_probe.json"))
    ap.add_argument("--orifice-resolution", type=int, nargs="+", metavar="SPACINGS",
                    help="only the orifice at these hole widths (spacings), the defaults otherwise")
    ap.add_argument("--resolution-out", type=Path, default=Path("benchmarks/results/orifice_resolution.json"))
    args = ap.parse_args()
    if args.orifice_resolution:
        if min(args.orifice_resolution) < 1:
            raise SystemExit(f"--orifice-resolution: hole widths are whole spacings >= 1, got {args.orifice_resolution}")
        orifice_resolution(args.orifice_resolution, args.resolution_out)
        return
    if args.probe:
        probe(args.probe, args.probe_out)
        return
    if not args.skip_validation:
        validate(args.validation_out, args.orifice_holes, args.edge_rays)
    if args.skip_speed:
        return
    devices = ["cpu"] + (["cuda"] if wp.get_cuda_device_count() > 0 else [])
    rows = [run(s, d, args.frames, None, args.edge_rays) for d in devices for s in args.sizes]
    result = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores", "note": "Warp CPU kernels run on one core",
              "rows": rows}
    _write(args.out, result)
    print(f"{'device':6s} {'spacing':>8s} {'N':>6s} {'sub x it':>8s} {'ms/frame':>9s} {'rho mean':>9s} {'rho p99':>8s}")
    for r in rows:
        print(f"{r['device']:6s} {r['spacing_m']:8.3f} {r['particles']:6d} {r['substeps']:>4d} x {r['iterations']:<2d} "
              f"{r['ms_per_frame']:9.1f} {r['density_mean']:9.4f} {r['density_p99']:8.4f}")


if __name__ == "__main__":
    main()
