"""The paper's evaluation suite: Table 1, Figure 9 and the rollout snapshots, from one command.

Stages pass files: test sets are episode files (generated when missing), every model's rollout on
every set is a rollout file under ``OUT/rollouts/``, and the tables and figures are computed from
those files alone, so a rerun only redoes what is missing. Beside the models, every set gets the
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
from fluidmanip.evaluation import comparison
from fluidmanip.evaluation.evaluate import HISTORY, evaluate_file
from fluidmanip.atomic import atomic_file
from fluidmanip.files import write_json, write_text
from fluidmanip.trivial.registry import REFERENCES, check_model_names, reference_rollouts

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
                 episodes: int | None = None) -> dict[tuple[str, str], Path]:
    """Roll every model out on every set (its first ``episodes`` episodes, ``frames`` frames), and write the
    references' rollouts beside them; an existing rollout file is kept. Keys are ``(model or reference, set)``.

    ``project_crossings`` turns the crossing projection on for every model (offset half a particle
    spacing), so that all models are compared under the same post-step correction.
    """
    from fluidmanip.checkpoint import load, simulator_from_checkpoint  # the learned side: loaded only to roll out
    from fluidmanip.rollout import rollout_file

    check_model_names(checkpoints)
    paths = {}
    for model, ckpt in checkpoints.items():
        sim = None
        for name, data in sets.items():
            path = out / "rollouts" / f"{model}-{name}.h5"
            if not path.exists():
                if sim is None:
                    over = {"crossing_offset": 0.5 * float(load(ckpt).get("spacing", 0.006))} if project_crossings else {}
                    sim, _ = simulator_from_checkpoint(ckpt, device, **over)
                rollout_file(sim, data, path, checkpoint=str(ckpt), model_name=model, frames=frames,
                             episodes=None if episodes is None else list(range(episodes)))
            paths[(model, name)] = path
    for name, data in sets.items():
        refs = reference_rollouts(data, out / "rollouts", name, frames=frames, device=device,
                                  episodes=None if episodes is None else list(range(episodes)))
        paths.update({(ref, name): p for ref, p in refs.items()})
    return paths


def summarize(rollouts: dict[tuple[str, str], Path]) -> dict:
    """Per (model, set): mean and std over episodes of the mean Chamfer (mm), its step-wise curve
    (mean, median, median absolute deviation), and ms per step."""
    out = {}
    for (model, name), path in rollouts.items():
        r = evaluate_file(path, leaks=True)
        curves = np.array([e["chamfer_curve_mm"] for e in r["episodes"]])
        med = np.median(curves, 0)
        out.setdefault(model, {})[name] = {
            "kind": r["kind"],
            "solver": r["solver"],
            "chamfer_mm_mean": r["chamfer_mm_mean"],
            "chamfer_mm_std": r["chamfer_mm_std"],
            "ms_per_step": r["ms_per_step_mean"],
            "particles": int(np.mean([e["particles"] for e in r["episodes"]])),
            "episodes": len(r["episodes"]),
            "leak_fraction_predicted": float(np.mean([e["leak_fraction_predicted"] for e in r["episodes"]])),
            "leak_fraction_max": float(np.max([e["leak_fraction_predicted"] for e in r["episodes"]])),
            "poured_gap_max": float(np.max([e.get("poured_gap", np.nan) for e in r["episodes"]])),
            "density_gap_max": float(np.max([e["density_gap"] for e in r["episodes"]])),
            "curve_mean": curves.mean(0).tolist(),
            "curve_median": med.tolist(),
            "curve_mad": np.median(np.abs(curves - med), 0).tolist(),
            "rollouts": str(path),
        }
    return out


def with_earlier_rows(summary: dict, out: Path) -> dict:
    """``summary`` with the rows of ``out/results.json`` for the models it lacks put first (an earlier run's
    learned rows, when only the references were rolled out now)."""
    path = Path(out) / "results.json"
    earlier = json.loads(path.read_text()) if path.is_file() else {}
    return {**{m: rows for m, rows in earlier.items() if m not in summary}, **summary}


def ground_truth_note(summary: dict) -> list[str]:
    """A warning, when the rows were scored against ground truths of different solver settings (or settings
    not recorded), naming which rows came from which; nothing when they all agree."""
    groups: dict[str, list[str]] = {}
    for m, rows in summary.items():
        for row in rows.values():
            key = json.dumps(row["solver"], sort_keys=True) if row.get("solver") else ""
            if m not in groups.setdefault(key, []):
                groups[key].append(m)
    if len(groups) < 2:
        return []
    parts = []
    for key, models in groups.items():
        if key:
            solver = json.loads(key)
            brief = ", ".join(f"{k} {solver[k]}" for k in ("friction", "film_coulomb", "coulomb", "substeps") if k in solver)
            parts.append(f"{', '.join(models)}: test sets of the solver settings recorded in their rollouts ({brief}, ...)")
        else:
            parts.append(f"{', '.join(models)}: test sets whose solver settings the results do not record (measured before they were)")
    return ["> **Rows from different ground truths.** " + "; ".join(parts) + ". Rows of different ground truths were not "
            "scored on the same episodes: compare them as orders of magnitude, not digit by digit."]


def kinds(summary: dict) -> dict[str, comparison.PredictorKind | None]:
    """Each row's kind (learned, trivial, floor) from its results."""
    return {m: comparison.kind_of(next(iter(rows.values()), {}), m) for m, rows in summary.items()}


def _ordered(summary: dict) -> list[str]:
    """Learned models first, then the trivial predictors, then the floor."""
    k = kinds(summary)
    order = [comparison.LEARNED, comparison.TRIVIAL, comparison.FLOOR]
    return sorted(summary, key=lambda m: order.index(k[m]) if k[m] in order else len(order))


def table1(summary: dict, sets: list[str]) -> str:
    """Markdown Table 1: mean ± std Chamfer (mm) per model and set, the best learned value per row in bold; then
    the references' columns (marked by kind) and, in words, every learned value that loses to a trivial one."""
    models = _ordered(summary)
    k = kinds(summary)
    heads = [m if k[m] is comparison.LEARNED else f"{m} ({k[m].value})" for m in models]
    lines = ["| Test set | N | " + " | ".join(heads) + " |", "|---|---|" + "---|" * len(models)]
    for name in sets:
        vals = [summary[m].get(name, {}).get("chamfer_mm_mean", np.nan) if k[m] is comparison.LEARNED else np.nan for m in models]
        best = int(np.nanargmin(vals)) if np.isfinite(vals).any() else -1
        n = next((summary[m][name]["particles"] for m in models if name in summary[m]), 0)
        cells = []
        for i, m in enumerate(models):
            if name not in summary[m]:
                cells.append("–")
                continue
            cell = f"{summary[m][name]['chamfer_mm_mean']:.2f} ± {summary[m][name]['chamfer_mm_std']:.2f}"
            cells.append(f"**{cell}**" if i == best else cell)
        lines.append(f"| {name} | {n} | " + " | ".join(cells) + " |")
    table = {name: {m: summary[m][name]["chamfer_mm_mean"] for m in models if name in summary[m]} for name in sets}
    words = comparison.verdict_lines(table, k, "Chamfer distance, mm")
    present = {m: REFERENCES[m].description for m in models if m in REFERENCES}
    if words:
        lines += ["", *words, "", *comparison.reference_legend(present)]
    note = ground_truth_note(summary)
    if note:
        lines += ["", *note]
    return "\n".join(lines) + "\n"


def physics_table(summary: dict, sets: list[str]) -> str:
    """Markdown: per model and set, the mean Chamfer (mm) and the worst episode's leaks at the last frame,
    poured-fraction gap and density gap (the learned-physics limits: 8 mm, 1 %, 0.10, 10 %)."""
    lines = ["| model | set | Chamfer mm | leaks (max) | poured gap (max) | density gap (max) |", "|---|---|---|---|---|---|"]
    for m in _ordered(summary):
        rows = summary[m]
        for name in sets:
            if name not in rows:
                continue
            r = {"leak_fraction_max": np.nan, "poured_gap_max": np.nan, "density_gap_max": np.nan, **rows[name]}
            # Rows of results written before a measure existed show it as nan.
            lines.append(f"| {m} | {name} | {r['chamfer_mm_mean']:.1f} | {100 * r['leak_fraction_max']:.1f} % | "
                         f"{r['poured_gap_max']:.2f} | {100 * r['density_gap_max']:.0f} % |")
    return "\n".join(lines) + "\n"


def figure9(summary: dict, sets: list[str], path: Path) -> Path:
    """Step-wise Chamfer curves per set (one panel each), one line per model, median ± MAD bands."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cols = min(3, len(sets))
    rows = int(np.ceil(len(sets) / cols))
    fig = Figure(figsize=(4.2 * cols, 3.2 * rows), dpi=130)
    FigureCanvasAgg(fig)
    k = kinds(summary)
    styles = {comparison.TRIVIAL: "--", comparison.FLOOR: ":"}  # references drawn thin and dashed (trivial) or dotted (floor), no band
    for i, name in enumerate(sets):
        ax = fig.add_subplot(rows, cols, i + 1)
        for model in _ordered(summary):
            if name not in summary[model]:
                continue
            s = summary[model][name]
            t = np.arange(len(s["curve_mean"]))
            med, mad = np.array(s["curve_median"]), np.array(s["curve_mad"])
            ref = k[model] in styles
            (line,) = ax.plot(t[HISTORY + 1:], np.array(s["curve_mean"])[HISTORY + 1:], label=model, lw=1.0 if ref else 1.4,
                              ls=styles.get(k[model], "-"))
            if not ref:
                ax.fill_between(t[HISTORY + 1:], np.maximum(med - mad, 0)[HISTORY + 1:], (med + mad)[HISTORY + 1:],
                                color=line.get_color(), alpha=0.2, lw=0)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("frame")
        ax.set_ylabel("Chamfer (mm)")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_file(path, ".png") as tmp:
        fig.savefig(tmp)
    return path


def _panels(rollouts: dict[tuple[str, str], Path], name: str, episode: int):
    """``(panels, objects)`` of one episode of set ``name``: ground truth first, then every model."""
    import h5py

    from fluidmanip.viz.render import RenderObject

    panels, objects = [], None
    for (model, set_name), rpath in rollouts.items():
        if set_name != name:
            continue
        with h5py.File(rpath, "r") as f:
            key = sorted(f["episodes"])[episode]
            g = f["episodes"][key]
            if objects is None:
                panels.append(("ground truth", g["positions"][()]))
                objects = []
                for k, (obj_name, mesh) in enumerate(zip(g.attrs["object_names"], g.attrs["object_meshes"])):
                    mesh = mesh.decode() if isinstance(mesh, bytes) else str(mesh)
                    objects.append(RenderObject(name=str(obj_name), vertices=f["meshes"][mesh]["vertices"][()],
                                                faces=f["meshes"][mesh]["faces"][()], poses=g["poses"][()][:, k],
                                                is_floor=bool(g.attrs["object_plane"][k])))
            panels.append((model, g["predicted"][()]))
    return panels, objects


def snapshots(rollouts: dict[tuple[str, str], Path], name: str, path: Path, episode: int = 0) -> Path | None:
    """Ground truth and every model's rollout of one episode of set ``name``, side by side over time."""
    from fluidmanip.viz.render import render_snapshots

    panels, objects = _panels(rollouts, name, episode)
    if objects is None:
        return None
    frames = len(panels[0][1])
    render_snapshots(path, panels, objects, sorted({int(x) for x in np.linspace(HISTORY, frames - 1, 5)}))
    return path


def video(rollouts: dict[tuple[str, str], Path], name: str, path: Path, episode: int = 0) -> Path | None:
    """mp4 of one episode of set ``name``: ground truth | every model, side by side."""
    from fluidmanip.viz.render import render_video

    panels, objects = _panels(rollouts, name, episode)
    if objects is None:
        return None
    render_video(path, panels, objects, stride=2, progress=False, panel_size=(480, 360))
    return path


TABLE3_OBJECTS = ("vase", "beaker", "wine_bottle", "martini", "wine", "teapot")


def table3(objects=TABLE3_OBJECTS, factor: float = 3.0) -> str:
    """Markdown: vertices (mesh nodes) and mesh edges per object, for our models and the baselines'
    oversampled meshes (the paper's Table 3)."""
    from fluidmanip.geometry.mesh_catalog import get_mesh
    from fluidmanip.geometry.oversample import mesh_edges, oversample

    lines = ["| object | ours: nodes | ours: edges | baselines: nodes | baselines: edges |", "|---|---|---|---|---|"]
    for name in objects:
        m = get_mesh(name)
        v, f = oversample(m.vertices, m.faces, factor)
        lines.append(f"| {name} | {len(m.vertices)} | {len(mesh_edges(m.faces))} | {len(v)} | {len(mesh_edges(f))} |")
    return "\n".join(lines) + "\n"


def write_suite_report(summary: dict, rollouts: dict, out: Path, objects=TABLE3_OBJECTS, suite: str = "paper",
                       videos: bool = False) -> list[Path]:
    sets = list(dict.fromkeys(name for _, name in rollouts))
    written = [write_text(out / "table1.md", table1(summary, sets)), write_json(out / "results.json", summary),
               write_text(out / "physics.md", physics_table(summary, sets)), write_text(out / "table3_graph_sizes.md", table3(objects))]
    written.append(figure9(summary, sets, out / "figure9_chamfer_curves.png"))
    # Pictures show the ground truth and the learned models; the references' numbers are in the tables.
    k = kinds(summary)
    rollouts = {key: p for key, p in rollouts.items() if k.get(key[0]) is comparison.LEARNED}
    for name in SNAPSHOT_SETS.get(suite, ()):
        if name in sets:
            stem = name.lower().replace('-', '_')
            p = snapshots(rollouts, name, out / f"snapshots_{stem}.png")
            if p:
                written.append(p)
            if videos:
                p = video(rollouts, name, out / f"video_{stem}.mp4")
                if p:
                    written.append(p)
    return written
