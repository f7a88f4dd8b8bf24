"""The training-recipe ablation table: checkpoints trained by configs/recipe/*.yaml, compared on the same
held-out rollouts (raw network, no crossing projection, all frames) and the free-fall probe.

    python benchmarks/recipe_ablation.py paper=runs/recipe/paper/checkpoint.pt physics=runs/recipe/physics/checkpoint.pt \
        [--sets Rotation,Wine-Beaker] [--episodes 2] [--data-dir data/suite] [--out results/recipe]

Per row: the options that differ from the first row's config, the steps trained, and per test set the
mean Chamfer (mm) and the worst episode's leaks, poured-fraction gap and density gap. Writes
``OUT/ablation.json`` and ``OUT/ablation.md``; rollout files go to ``OUT/rollouts`` (not committed).

Rows evaluated by separate runs (e.g. in parallel, each with its own ``--out``) are joined into one table,
their options compared with the first row's, without rolling anything out again::

    python benchmarks/recipe_ablation.py --merge a/ablation.json b/ablation.json --out results/recipe
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
from pathlib import Path  # noqa: E402

import torch  # noqa: E402

from fluidmanip import checkpoint  # noqa: E402
from fluidmanip.experiments import suite  # noqa: E402
from fluidmanip.experiments.probes import free_fall  # noqa: E402
from fluidmanip.files import write_text  # noqa: E402

OPTIONS = ("latent", "processor_steps", "r_liquid", "r_object", "noise", "batch_size", "lr_init", "lr_final",
           "invariant_features", "gravity_given", "contact_growth", "density_feature", "pushforward", "pushforward_after",
           "surface_velocity", "signed_walls", "noise_correction", "loss", "huber_delta", "linear_skip", "drift", "floor_catch")


def frames_within(curve: list[float], limit_mm: float) -> int:
    """Frames from the start before the Chamfer curve (mm per frame) first exceeds ``limit_mm`` (its length if never)."""
    over = [i for i, c in enumerate(curve) if c > limit_mm]
    return over[0] if over else len(curve)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", nargs="*", help="NAME=CHECKPOINT")
    ap.add_argument("--merge", type=Path, nargs="+", default=None, help="join the rows of these ablation.json files instead")
    ap.add_argument("--sets", default="Rotation,Wine-Beaker")
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--data-dir", type=Path, default=Path("data/suite"))
    ap.add_argument("--out", type=Path, default=Path("results/recipe"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--frames", type=int, default=None, help="test episodes' length (default 415)")
    args = ap.parse_args()
    if bool(args.rows) == bool(args.merge):
        ap.error("give NAME=CHECKPOINT rows, or --merge with ablation.json files")
    if args.merge:
        rows = [r for path in args.merge for r in json.loads(path.read_text())]
        base = checkpoint.load(rows[0]["checkpoint"])["config"]
        for r in rows:
            cfg = checkpoint.load(r["checkpoint"])["config"]
            r["differs"] = {k: cfg.get(k) for k in OPTIONS if cfg.get(k) != base.get(k)}
        names = list(rows[0]["sets"])
        write_tables(rows, names, args.out)
        return
    torch.set_num_threads(args.threads)
    ckpts = dict(r.split("=", 1) for r in args.rows)
    sets = suite.test_sets("paper", args.data_dir, args.episodes, 2, args.frames, only=args.sets.split(","))
    rollouts = suite.run_rollouts({k: Path(v) for k, v in ckpts.items()}, sets, args.out, episodes=args.episodes)
    summary = suite.summarize(rollouts)
    base = None
    rows = []
    for name, path in ckpts.items():
        ck = checkpoint.load(path)
        cfg = ck["config"]
        base = base or cfg
        sim, _ = checkpoint.simulator_from_checkpoint(path)
        rows.append({"name": name, "checkpoint": path, "steps": int(ck["step"]),
                     "differs": {k: cfg.get(k) for k in OPTIONS if cfg.get(k) != base.get(k)},
                     "free_fall": free_fall(sim, float(ck["spacing"])), "sets": summary[name]})
    write_tables(rows, list(sets), args.out)


def write_tables(rows: list[dict], names: list[str], out: Path) -> None:
    """``OUT/ablation.json`` (the rows) and ``OUT/ablation.md`` (the two tables), printed too."""
    write_text(out / "ablation.json", json.dumps(rows))  # one line: it holds per-frame curves
    head = "| row | options | steps | " + " | ".join(f"{n} Chamfer mm / leaks / poured gap / density gap" for n in names) + " | free fall a/g |"
    lines = [head, "|" + "---|" * (4 + len(names))]
    for r in rows:
        opts = ", ".join(f"{k}={v}" for k, v in r["differs"].items()) or "(first row)"
        cells = []
        for n in names:
            s = r["sets"][n]
            cells.append(f"{s['chamfer_mm_mean']:.1f} / {100 * s['leak_fraction_max']:.0f} % / {s['poured_gap_max']:.2f} / "
                         f"{100 * s['density_gap_max']:.0f} %")
        lines.append(f"| {r['name']} | {opts} | {r['steps']} | " + " | ".join(cells) + f" | {r['free_fall']['acceleration_over_g']:.2f} |")
    lines += ["", "| row | set | Chamfer at frame 30 / 60 / 120 (mm) | frames until 10 mm |", "|---|---|---|---|"]
    for r in rows:
        for n in names:
            curve = r["sets"][n]["curve_mean"]
            at = " / ".join(f"{curve[min(f, len(curve) - 1)]:.1f}" for f in (30, 60, 120))
            lines.append(f"| {r['name']} | {n} | {at} | {frames_within(curve, 10.0)} |")
    text = "\n".join(lines) + "\n"
    write_text(out / "ablation.md", text)
    print(text)


if __name__ == "__main__":
    main()
