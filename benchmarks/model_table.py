"""The learned-physics table of one checkpoint: every test set, the raw network and with the crossing projection.

    python benchmarks/model_table.py CHECKPOINT [--sets Translation,Rotation,Full-Body,Wine-Beaker,Martini-Bottle] \
        [--episodes 4] [--data-dir data/suite] [--out results/model] [--floor-catch] [--offset SPACINGS] \
        [--modes raw,projected]

Per set and mode (``raw``: no crossing projection; ``projected``: the slip projection at ``--offset`` spacings, else
the offset the checkpoint was trained with, else the projection's default), over the first ``--episodes`` held-out episodes at all their frames:
the mean Chamfer distance (mm), the worst episode's leaks at the last frame (share of particles inside a
wall or below the floor), its largest poured-fraction gap and its largest density gap, and the mean Chamfer
of the trivial predictor that carries the liquid rigidly with its container (``carried``; the ratio is
carried / model, above 1 where the model wins). Each limit of the learned-physics goal is checked per cell:
leaks <= 1 %, Chamfer <= 8 mm, poured gap <= 0.10, density gap <= 10 %.

Writes ``OUT/table.json`` and ``OUT/table.md`` (printed too); rollout files go to ``OUT/rollouts`` (not
committed) and an existing one is kept, so a rerun only rolls out what is missing.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
from pathlib import Path  # noqa: E402

import torch  # noqa: E402

from fluidmanip import checkpoint  # noqa: E402
from fluidmanip.experiments import suite  # noqa: E402
from fluidmanip.files import write_text  # noqa: E402
from fluidmanip.projection import default_offset  # noqa: E402
from fluidmanip.rollout import rollout_file  # noqa: E402
from fluidmanip.trivial.registry import reference_rollouts  # noqa: E402

SETS = "Translation,Rotation,Full-Body,Wine-Beaker,Martini-Bottle"
# The learned-physics goal per cell: the largest leak share, mean Chamfer (mm), poured-fraction and density gaps.
LIMITS = {"leaks": 0.01, "chamfer_mm": 8.0, "poured_gap": 0.10, "density_gap": 0.10}


def projection_offset(ckpt: dict, spacings: float | None = None) -> float:
    """The crossing offset of the ``projected`` mode (m): ``spacings`` liquid spacings when given, else the
    checkpoint's own, else :func:`fluidmanip.projection.default_offset`."""
    spacing = float(ckpt.get("spacing", 0.006))
    if spacings is not None:
        return spacings * spacing
    baked = float(ckpt["graph"].get("crossing_offset", 0.0) or 0.0)
    return baked if baked > 0 else default_offset(spacing)


def roll_out(path: Path, sets: dict[str, Path], out: Path, episodes: int, frames: int | None,
             graph: dict | None = None, offset_spacings: float | None = None,
             modes: tuple[str, ...] = ("raw", "projected")) -> dict:
    """Rollout files of both modes and of the carried reference: ``{(mode, set): path}``. ``graph`` overrides
    graph settings of the checkpoint in both modes (e.g. ``{"floor_catch": True}``)."""
    ckpt = checkpoint.load(path)
    offsets = {mode: offset for mode, offset in (("raw", 0.0), ("projected", projection_offset(ckpt, offset_spacings)))
               if mode in modes}
    files = {}
    for mode, offset in offsets.items():
        sim = None
        for name, data in sets.items():
            dest = out / "rollouts" / f"{mode}-{name}.h5"
            if not dest.exists():
                if sim is None:
                    sim, _ = checkpoint.simulator_from_checkpoint(path, "cpu", **{**(graph or {}), "crossing_offset": offset})
                rollout_file(sim, data, dest, checkpoint=str(path), model_name=mode, frames=frames,
                             episodes=list(range(episodes)))
            files[(mode, name)] = dest
    for name, data in sets.items():
        refs = reference_rollouts(data, out / "rollouts", name, frames=frames, episodes=list(range(episodes)),
                                  names=["carried"])
        files[("carried", name)] = refs["carried"]
    return files


def cell(summary: dict, mode: str, name: str) -> dict:
    """One table cell: the four measured figures, the ratio to the carried predictor, and which limits hold."""
    s, ref = summary[mode][name], summary["carried"][name]
    row = {"chamfer_mm": s["chamfer_mm_mean"], "leaks": s["leak_fraction_max"], "poured_gap": s["poured_gap_max"],
           "density_gap": s["density_gap_max"], "carried_chamfer_mm": ref["chamfer_mm_mean"],
           "episodes": s["episodes"], "frames": len(s["curve_mean"])}
    row["ratio_to_carried"] = ref["chamfer_mm_mean"] / s["chamfer_mm_mean"] if s["chamfer_mm_mean"] > 0 else math.inf
    row["meets"] = {k: bool(row[k] <= limit) for k, limit in LIMITS.items()}
    return row


def markdown(result: dict) -> str:
    extra = "".join(f", {k} = {v}" for k, v in result.get("graph_overrides", {}).items())
    offset = result.get("projection_offset_m")
    extra += f", projection offset {1000 * offset:g} mm" if offset else ""
    lines = [f"Checkpoint `{result['checkpoint']}` ({result['steps']} steps{extra}), {result['episodes']} held-out episodes "
             "per set, all frames. A cell in bold meets its limit (leaks <= 1 %, Chamfer <= 8 mm, poured gap <= 0.10, "
             "density gap <= 10 %).", "",
             "| set | mode | Chamfer (mm) | carried / model | leaked | largest poured gap | largest density gap |",
             "|---|---|---|---|---|---|---|"]

    def mark(text: str, ok: bool) -> str:
        return f"**{text}**" if ok else text

    for name, modes in result["sets"].items():
        for mode, c in modes.items():
            m = c["meets"]
            chamfer, leaks = f"{c['chamfer_mm']:.1f}", f"{100 * c['leaks']:.1f} %"
            poured, density = f"{c['poured_gap']:.2f}", f"{100 * c['density_gap']:.0f} %"
            lines.append(f"| {name} | {mode} | {mark(chamfer, m['chamfer_mm'])} | {c['ratio_to_carried']:.2f} | "
                         f"{mark(leaks, m['leaks'])} | {mark(poured, m['poured_gap'])} | "
                         f"{mark(density, m['density_gap'])} |")
    met = sum(all(c["meets"].values()) for modes in result["sets"].values() for c in modes.values())
    total = sum(len(modes) for modes in result["sets"].values())
    lines += ["", f"Cells meeting all four limits: {met} of {total}."]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--sets", default=SETS, help="comma-separated test sets of the paper suite")
    ap.add_argument("--episodes", type=int, default=4, help="held-out episodes per set (the first ones of each file)")
    ap.add_argument("--data-dir", type=Path, default=Path("data/suite"))
    ap.add_argument("--frames", type=int, default=None, help="test episodes' length when they must be generated (415)")
    ap.add_argument("--out", type=Path, default=Path("results/model"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--offset", type=float, default=None, metavar="SPACINGS",
                    help="crossing offset of the projected mode in liquid spacings (default: the checkpoint's own, "
                         "else the projection's default)")
    ap.add_argument("--modes", default="raw,projected", help="comma-separated modes to roll out: raw, projected")
    ap.add_argument("--floor-catch", action="store_true",
                    help="roll out with the floor_catch graph option on, whatever the checkpoint was trained with")
    args = ap.parse_args()
    if args.offset is not None and not args.offset > 0:
        ap.error(f"--offset must be a positive number of spacings, got {args.offset}")
    modes = tuple(m for m in args.modes.split(",") if m)
    if not modes or not set(modes) <= {"raw", "projected"}:
        ap.error(f"--modes takes raw and/or projected, comma-separated; got {args.modes!r}")
    if not args.checkpoint.is_file():
        ap.error(f"{args.checkpoint} is not a file; give a checkpoint written by `fluidmanip train`")
    torch.set_num_threads(args.threads)
    sets = suite.test_sets("paper", args.data_dir, args.episodes, 2, args.frames, only=args.sets.split(","))
    graph = {"floor_catch": True} if args.floor_catch else {}
    summary = suite.summarize(roll_out(args.checkpoint, sets, args.out, args.episodes, args.frames, graph, args.offset, modes))
    ckpt = checkpoint.load(args.checkpoint)
    result = {"checkpoint": str(args.checkpoint), "steps": int(ckpt["step"]), "episodes": args.episodes,
              "graph_overrides": graph,
              "projection_offset_m": projection_offset(ckpt, args.offset), "limits": LIMITS,
              "sets": {name: {mode: cell(summary, mode, name) for mode in modes} for name in sets}}
    write_text(args.out / "table.json", json.dumps(result, indent=1))
    text = markdown(result)
    write_text(args.out / "table.md", text)
    print(text)


if __name__ == "__main__":
    main()
