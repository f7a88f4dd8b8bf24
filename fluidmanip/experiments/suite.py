"""The paper's evaluation suite: Table 1, Figure 9 and the rollout snapshots, from one command.

Stages pass files: test sets are episode files (generated when missing), every model's rollout on
every set is a rollout file under ``OUT/rollouts/``, and the tables and figures
(:mod:`fluidmanip.reports.suite_tables`, :mod:`fluidmanip.reports.suite_figures`) are computed from those
files alone, so a rerun only redoes what is missing. Each (model, set)'s row of the tables is kept beside its
rollout file as ``<name>.row.json`` (a few kB, committed with the results, where the rollout files are not): a
row whose rollout file is gone is used as it is, so a suite that takes longer than a machine keeps its files can
go on from the rows alone. Beside the models, every set gets the
references' rollout files (:mod:`fluidmanip.trivial.registry`: the trivial predictors static, carried
and ballistic, and the chaos floor); Table 1 shows them and names, in words, a learned value that loses
to a trivial one.

    fluidmanip evaluate --suite paper --models full,ablated,gns,mgn,mgn_star \\
        --checkpoints runs/full/checkpoint.pt,...  --data-dir data/suite --out results/paper
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fluidmanip.errors import ConfigError
from fluidmanip.evaluation.evaluate import evaluate_file
from fluidmanip.files import write_json, write_text
from fluidmanip.graph.build import HISTORY  # frames 0..H of every rollout are ground truth
from fluidmanip.reports import comparison, paired
from fluidmanip.reports.suite_figures import figure9, snapshots, video
from fluidmanip.reports.suite_tables import TABLE3_OBJECTS, kinds, physics_table, table1, table3
from fluidmanip.trivial.registry import check_model_names, reference_rollouts

# Test-set name -> scene family (the paper's Table 1 rows, plus the teapot of its Figure 1).
SUITES = {
    "paper": {
        "Translation": "translation",
        "Rotation": "rotation",
        "Full-Body": "fullbody",
        "Wine-Beaker": "wine_beaker",
        "Martini-Bottle": "martini_bottle",
        "Teapot": "teapot",
    },
    # Zero-shot manipulations (the paper's Section 4.4): models trained on the pour families only.
    "novel": {
        "Stirring": "stirring",
        "Scooping": "scooping",
        "Two-Jugs": "two_jugs",
        "Teapot": "teapot",
    },
}
# The paper's unseen shapes per suite (pooled in the paired differences).
UNSEEN = {"paper": ("Wine-Beaker", "Martini-Bottle")}
# The pair whose per-episode differences the report gives (the paper's claim: Full beats GNS).
PAIR = ("full", "gns")
# Sets whose first episode is drawn as a snapshot grid (and, with --videos, a video) of all models.
SNAPSHOT_SETS = {
    "paper": ("Wine-Beaker", "Martini-Bottle"),
    "novel": ("Stirring", "Scooping", "Two-Jugs", "Teapot"),
}


def test_sets(suite: str, data_dir: Path, episodes: int, seed: int, frames: int | None, workers: int = 1,
              only: list[str] | None = None) -> dict[str, Path]:
    """Episode files of the suite's test sets (all, or the names in ``only``) under ``data_dir`` (generated,
    or resumed, when incomplete)."""
    from fluidmanip.data.generate import generate

    if suite not in SUITES:
        raise ConfigError(f"unknown suite {suite!r}; choose one of {', '.join(SUITES)}")
    unknown = [n for n in only or [] if n not in SUITES[suite]]
    if unknown:
        raise ConfigError(f"unknown test set {unknown[0]!r} in suite {suite!r}; choose from {', '.join(SUITES[suite])}")
    out = {}
    for name, family in SUITES[suite].items():
        if only and name not in only:
            continue
        path = Path(data_dir) / f"{family}-test.h5"
        generate(family, episodes, seed, path, workers=workers, frames=frames, progress=True)
        out[name] = path
    return out


def run_rollouts(checkpoints: dict[str, Path], sets: dict[str, Path], out: Path, device: str = "cpu",
                 frames: int | None = None, project_crossings: bool = False,
                 episodes: int | None = None, references_dir: Path | None = None) -> dict[tuple[str, str], Path]:
    """Roll every model out on every set (its first ``episodes`` episodes, ``frames`` frames), and write the
    references' rollouts beside them (or into ``references_dir``, so that a raw and a projected suite share
    them); an existing rollout file is kept. Keys are ``(model or reference, set)``.

    ``project_crossings`` turns the crossing projection on for every model (offset half a particle
    spacing), so that all models are compared under the same post-step correction.
    """
    from fluidmanip.checkpoint import load, simulator_from_checkpoint  # the learned side: loaded only to roll out
    from fluidmanip.projection import default_offset
    from fluidmanip.rollout import rollout_file

    check_model_names(checkpoints)
    paths = {}
    for model, ckpt in checkpoints.items():
        sim = None
        for name, data in sets.items():
            path = out / "rollouts" / f"{model}-{name}.h5"
            if not path.exists() and not has_row(path, episodes):
                if sim is None:
                    over = {"crossing_offset": default_offset(load(ckpt).get("spacing", 0.006))} if project_crossings else {}
                    sim, _ = simulator_from_checkpoint(ckpt, device, **over)
                rollout_file(sim, data, path, checkpoint=str(ckpt), model_name=model, frames=frames,
                             episodes=None if episodes is None else list(range(episodes)))
            paths[(model, name)] = path
    for name, data in sets.items():
        refs = reference_rollouts(data, Path(references_dir or out / "rollouts"), name, frames=frames, device=device,
                                  episodes=None if episodes is None else list(range(episodes)),
                                  cached=lambda p: has_row(p, episodes))
        paths.update({(ref, name): p for ref, p in refs.items()})
    return paths


def row_path(rollout: Path) -> Path:
    """Where the table row of the rollout file ``rollout`` is kept: beside it, ``<stem>.row.json``."""
    rollout = Path(rollout)
    return rollout.with_name(rollout.stem + ".row.json")


def has_row(rollout: Path, episodes: int | None = None) -> bool:
    """Whether a kept row stands for ``rollout`` (with ``episodes``, only a row of that many episodes)."""
    p = row_path(rollout)
    if not p.is_file():
        return False
    try:
        row = json.loads(p.read_text())
    except (OSError, ValueError):
        return False
    return episodes is None or row.get("episodes") == episodes


def summarize(rollouts: dict[tuple[str, str], Path]) -> dict:
    """Per (model, set): mean and std over episodes of the mean Chamfer (mm), its step-wise curve
    (mean, median, median absolute deviation), ms per step, leaks at the last frame, and the share of the liquid
    that crossed a mesh wall during the rollout (tunnelling), the ground truth's beside it.

    Each row is written to :func:`row_path`; a kept row is used instead of its rollout file when that file is
    gone or older than the row (a rollout file written after its row is evaluated again)."""
    out = {}
    for (model, name), path in rollouts.items():
        path, kept = Path(path), row_path(path)
        if kept.is_file() and (not path.exists() or path.stat().st_mtime <= kept.stat().st_mtime):
            out.setdefault(model, {})[name] = json.loads(kept.read_text())
            continue
        if not path.exists():
            raise ConfigError(f"no rollout file {path} and no kept row {kept}: rerun the suite without "
                              "--references-only to roll it out")
        r = evaluate_file(path, leaks=True)
        curves = np.array([e["chamfer_curve_mm"] for e in r["episodes"]])
        med = np.median(curves, 0)
        leaks = [e["leak_fraction_predicted"] for e in r["episodes"]]
        crossed = [e.get("crossed_fraction_predicted", np.nan) for e in r["episodes"]]
        out.setdefault(model, {})[name] = {
            "kind": r["kind"],
            "solver": r["solver"],
            "chamfer_mm_mean": r["chamfer_mm_mean"],
            "chamfer_mm_std": r["chamfer_mm_std"],
            "ms_per_step": r["ms_per_step_mean"],
            "particles": int(np.mean([e["particles"] for e in r["episodes"]])),
            "episodes": len(r["episodes"]),
            "leak_fraction_predicted": float(np.mean(leaks)),
            "leak_fraction_max": float(np.max(leaks)),
            # per episode, in the test set's order (paired differences between models: reports.paired)
            "chamfer_mm_episodes": [float(e["chamfer_mm"]) for e in r["episodes"]],
            "leak_episodes": [float(x) for x in leaks],
            # tunnelling: the share of the liquid whose body-relative path crossed a mesh wall at least once
            "crossed_episodes": [float(x) for x in crossed],
            "crossed_fraction_mean": float(np.mean(crossed)),
            "crossed_fraction_ground_truth": float(np.mean([e.get("crossed_fraction_ground_truth", np.nan)
                                                            for e in r["episodes"]])),
            "curves_episodes": np.round(curves, 2).tolist(),
            "poured_gap_max": float(np.max([e.get("poured_gap", np.nan) for e in r["episodes"]])),
            "density_gap_max": float(np.max([e["density_gap"] for e in r["episodes"]])),
            "curve_mean": curves.mean(0).tolist(),
            "curve_median": med.tolist(),
            "curve_mad": np.median(np.abs(curves - med), 0).tolist(),
            "rollouts": str(path),
        }
        write_json(kept, out[model][name])
    return out


def with_earlier_rows(summary: dict, out: Path) -> dict:
    """``summary`` with the rows of ``out/results.json`` for the models it lacks put first (an earlier run's
    learned rows, when only the references were rolled out now)."""
    path = Path(out) / "results.json"
    earlier = json.loads(path.read_text()) if path.is_file() else {}
    return {**{m: rows for m, rows in earlier.items() if m not in summary}, **summary}


def write_suite_report(summary: dict, rollouts: dict, out: Path, objects=TABLE3_OBJECTS, suite: str = "paper",
                       videos: bool = False, pair: tuple[str, str] = PAIR) -> list[Path]:
    """Write the suite's pages into ``out``: ``results.json`` (``summary``), Table 1, the physics table, Table 3
    (graph sizes of ``objects``), Figure 9, and snapshots (with ``videos``, mp4s too) of the learned models on the
    suite's snapshot sets; with both models of ``pair`` in ``summary``, also their paired per-episode
    differences (``paired.md``, ``paired_curves.png``), and the snapshots show the episode and the frames where
    the two differ most. Returns the paths written."""
    sets = list(dict.fromkeys(name for _, name in rollouts))
    written = [write_text(out / "table1.md", table1(summary, sets)), write_json(out / "results.json", summary),
               write_text(out / "physics.md", physics_table(summary, sets)), write_text(out / "table3_graph_sizes.md", table3(objects))]
    written.append(figure9(summary, sets, out / "figure9_chamfer_curves.png"))
    a, b = pair
    paired_on = a in summary and b in summary
    if paired_on:
        groups = {"unseen shapes": [n for n in UNSEEN.get(suite, ()) if n in sets], "all sets": sets}
        rows = paired.paired_rows(summary, a, b, sets, groups)
        written.append(write_text(out / "paired.md", paired.paired_table(rows, a, b)))
        fig = paired.paired_figure(summary, a, b, sets, HISTORY + 1, out / "paired_curves.png")
        if fig:
            written.append(fig)
    # Pictures show the ground truth and the learned models; the references' numbers are in the tables.
    k = kinds(summary)
    # A model whose rollout file is gone (its row kept) is left out of the pictures.
    rollouts = {key: p for key, p in rollouts.items() if k.get(key[0]) is comparison.LEARNED and Path(p).exists()}
    for name in SNAPSHOT_SETS.get(suite, ()):
        if name in sets:
            stem = name.lower().replace('-', '_')
            where = paired.divergence(summary, a, b, name, HISTORY + 1) if paired_on else None
            episode, frames = 0, None
            if where is not None:
                last = len(summary[a][name]["curve_mean"]) - 1
                episode, frames = where[0], paired.snapshot_frames(where[1], HISTORY, last)
            p = snapshots(rollouts, name, out / f"snapshots_{stem}.png", episode=episode, frames=frames)
            if p:
                written.append(p)
            if videos:
                p = video(rollouts, name, out / f"video_{stem}.mp4")
                if p:
                    written.append(p)
    return written
