"""The manipulation results page: novel tasks, the two failure cases and MPC pouring, from result files.

``fluidmanip report manipulation --root results/manipulation`` reads what the other commands wrote
under ``ROOT`` and writes ``ROOT/README.md`` plus ``ROOT/mpc_pours.png``; it runs nothing itself:

    ROOT/novel/results.json            fluidmanip evaluate --suite novel ... --out ROOT/novel
    ROOT/novel-projected/results.json  the same with --project-crossings (optional; its learned rows are added)
    ROOT/two_jugs/two_jugs.json        fluidmanip experiment two-jugs ... --out ROOT/two_jugs
    ROOT/cement_mixer/cement_mixer.json  fluidmanip experiment cement-mixer ... --out ROOT/cement_mixer
    ROOT/tunnelling/tunnelling.json    fluidmanip experiment tunnelling ... --out ROOT/tunnelling
    ROOT/pour/*/report.json            fluidmanip control pour --target T ... --out ROOT/pour/target-T

A missing part is listed as missing rather than failing the page. Rows of the references (trivial
predictors, chaos floor; their ``kind`` in the result files) stand beside the learned rows, and a learned
value that loses to a trivial one is named in words under its table (:mod:`fluidmanip.reports.comparison`).
Hand-written notes the page keeps: ``ROOT/PROVENANCE.md`` (under the title) and ``ROOT/<part>/PROVENANCE.md``
(under that part's heading) say what the numbers were measured with; ``ROOT/NOTES.md`` is the discussion.
"""

from __future__ import annotations

import fnmatch
import json
from pathlib import Path

import numpy as np

from fluidmanip.reports import comparison
from fluidmanip.atomic import atomic_file
from fluidmanip.files import write_text

NAN = float("nan")


def _read(path: Path):
    return json.loads(path.read_text()) if path.is_file() else None


def _num(value, fmt: str) -> str:
    """``value`` formatted, or a dash where there is none (a reference has no step time)."""
    return fmt.format(value) if isinstance(value, (int, float)) and np.isfinite(value) else "–"


def _provenance(folder: Path) -> list[str]:
    """``folder/PROVENANCE.md`` as a block quote (what the numbers below were measured with), or nothing."""
    p = folder / "PROVENANCE.md"
    if not p.is_file():
        return []
    return ["> " + line if line else ">" for line in p.read_text().strip().splitlines()] + [""]


def _by_kind(names, kinds: dict) -> list[str]:
    order = [comparison.LEARNED, comparison.TRIVIAL, comparison.FLOOR]
    return sorted(names, key=lambda n: order.index(kinds[n]) if kinds.get(n) in order else -1)


def _label(name: str, kind) -> str:
    return name if kind in (comparison.LEARNED, None) else f"{name} ({kind.value})"


def _novel(root: Path) -> list[str]:
    res = _read(root / "novel" / "results.json")
    if res is None:
        return ["(missing: run `fluidmanip evaluate --suite novel`)"]
    kinds = {m: comparison.kind_of(next(iter(sets.values()), {}), m) for m, sets in res.items()}
    # The same suite with the crossing projection on: its learned rows beside the raw ones (its references
    # are the same rollouts, shown once).
    projected = _read(root / "novel-projected" / "results.json") or {}
    projected = {f"{m} + projection": sets for m, sets in projected.items()
                 if comparison.kind_of(next(iter(sets.values()), {}), m) is comparison.LEARNED}
    kinds.update({m: comparison.LEARNED for m in projected})
    res = {**res, **projected}
    lines = [*_provenance(root / "novel"),
             "| task | model | particles | Chamfer mm (mean ± std) | inside walls at end | density gap (max) | ms/step | episodes |",
             "|---|---|---|---|---|---|---|---|"]
    tasks = list(dict.fromkeys(name for sets in res.values() for name in sets))
    for name in tasks:
        for model in _by_kind([m for m in res if name in res[m]], kinds):
            r = res[model][name]
            lines.append(f"| {name} | {_label(model, kinds[model])} | {r.get('particles', '')} | {r['chamfer_mm_mean']:.1f} ± "
                         f"{r['chamfer_mm_std']:.1f} | {_num(r.get('leak_fraction_predicted'), '{:.3f}')} | "
                         f"{_num(100 * r['density_gap_max'] if 'density_gap_max' in r else None, '{:.0f} %')} | "
                         f"{_num(r.get('ms_per_step'), '{:.0f}')} | "
                         f"{r.get('episodes', '')} |")
    table = {name: {m: res[m][name]["chamfer_mm_mean"] for m in res if name in res[m]} for name in tasks}
    words = comparison.verdict_lines(table, kinds, "Chamfer distance, mm")
    lines += ["", *words] if words else ["", "(no trivial rows: rerun the suite command to add them)"]
    for folder in ("novel", "novel-projected"):
        pics = sorted((root / folder).glob("snapshots_*.png")) if (root / folder).is_dir() else []
        videos = sorted((root / folder).glob("video_*.mp4")) if (root / folder).is_dir() else []
        if pics or folder == "novel":
            lines += ["", f"Snapshots ({folder}): " + ", ".join(f"`{folder}/{p.name}`" for p in pics),
                      "Videos (ground truth | learned): " + (", ".join(f"`{folder}/{v.name}`" for v in videos) or "none")]
    tj = _read(root / "two_jugs" / "two_jugs.json")
    if tj:
        refs = list(dict.fromkeys(n for v in tj.values() for n in v.get("references", {})))
        rkinds = {"learned": comparison.LEARNED,
                  **{n: comparison.kind_of(v["references"][n]) for v in tj.values() for n in v.get("references", {})}}
        lines += ["", "Two jugs, together and each jug's liquid alone (`two_jugs/two_jugs_solo.png`):", "", *_provenance(root / "two_jugs"),
                  "| scene | particles | learned Chamfer mm | " + " | ".join(_label(n, rkinds[n]) for n in refs) + " |",
                  "|---|---|---|" + "---|" * len(refs)]
        lines += [f"| {k} | {v['particles']} | {v['chamfer_mm']:.1f} | "
                  + " | ".join(f"{v.get('references', {}).get(n, {}).get('chamfer_mm', NAN):.1f}" for n in refs) + " |"
                  for k, v in tj.items()]
        table = {k: {"learned": v["chamfer_mm"], **{n: e["chamfer_mm"] for n, e in v.get("references", {}).items()}}
                 for k, v in tj.items()}
        words = comparison.verdict_lines(table, rkinds, "Chamfer distance, mm")
        lines += ["", *words] if words else []
    return lines


def _cement(root: Path) -> list[str]:
    res = _read(root / "cement_mixer" / "cement_mixer.json")
    if res is None:
        return ["(missing: run `fluidmanip experiment cement-mixer`)"]
    spins = next(iter(res.values())).get("drum_rad_s", [])
    kinds = {k: comparison.kind_of(v, k) for k, v in res.items()}
    lines = [*_provenance(root / "cement_mixer"),
             "Angular velocity of the liquid about the drum axis after the 60-frame spin-up, mean over episodes, per "
             "episode, and the RMS gap to the ground-truth curve of the same episode (for the chaos floor: to the "
             "ground truth's own rerun) (`cement_mixer/cement_mixer_angular_velocity.png`):", "",
             "| who | mean rad/s | " + " | ".join(f"drum {w:+.1f} rad/s" for w in spins) + " | RMS gap to ground truth |",
             "|---|---|" + "---|" * len(spins) + "---|"]
    for k in _by_kind(res, kinds):
        v = res[k]
        eps = v.get("episodes_rad_s", [NAN] * len(spins))
        gap = v.get("rms_gap_to_ground_truth_rad_s")
        lines.append(f"| {_label(k, kinds[k])} | {v['mean_rad_s']:.3f} | " + " | ".join(f"{e:.3f}" for e in eps) + " | "
                     + ("" if gap is None else f"{gap:.3f}") + " |")
    gaps = {k: v.get("rms_gap_to_ground_truth_rad_s", NAN) for k, v in res.items()}
    words = comparison.verdict_lines({"cement mixer": gaps}, kinds, "RMS gap of the angular velocity, rad/s", "{:.3f}",
                                     " rad/s")
    lines += ["", *words] if words else ["", "(no trivial rows: rerun `fluidmanip experiment cement-mixer` to add them)"]
    return lines


def _tunnelling(root: Path) -> list[str]:
    res = _read(root / "tunnelling" / "tunnelling.json")
    if res is None:
        return ["(missing: run `fluidmanip experiment tunnelling`)"]
    speeds = sorted({s for rows in res.values() for s in rows}, key=float)
    lines = ["Per tilt speed: particles crossing a mesh wall per step; particles that crossed one at least once over "
             "the rollout (now inside or behind it); inside a wall and below the "
             "floor at the last frame (fractions of all particles; per-step curve `tunnelling/tunnelling_crossings.png`):",
             "", "The last two columns are one learned step from every true state (teacher forced; "
             "`tunnelling/tunnelling_leaks.png`): particles whose step enters or jumps a wall, and inside a wall after it.",
             "", "| who | speed | crossings / step | crossed a wall | inside walls at end | below floor at end | "
             "one step: enters or jumps a wall | one step: inside a wall |",
             "|---|---|---|---|---|---|---|---|"]
    nan = NAN
    kinds = {who: comparison.kind_of(next(iter(rows.values()), {}), who) for who, rows in res.items()}
    for who in _by_kind(res, kinds):
        rows = res[who]
        for sp in speeds:
            if sp in rows:
                r = rows[sp]
                lines.append(f"| {_label(who, kinds[who])} | {float(sp):g}× | {r.get('crossings', nan):.4f} | {r.get('crossed', nan):.3f} | "
                             f"{r.get('wall_leaks', nan):.3f} | {r.get('floor_leaks', nan):.3f} | "
                             f"{r.get('step_crossings', nan):.4f} | {r.get('step_inside', nan):.4f} |")
    words = []
    for key, what in (("crossings", "particles crossing a wall per step"), ("step_crossings", "one step: entering or jumping a wall")):
        table = {f"{float(sp):g}×": {who: rows[sp].get(key, nan) for who, rows in res.items() if sp in rows} for sp in speeds}
        words += ["", *comparison.verdict_lines(table, kinds, what, "{:.2g}", "")]  # fractions down to 1e-5: keep 2 digits
    if not any(words):
        words = ["", "(no trivial rows: rerun `fluidmanip experiment tunnelling` to add them)"]
    return [*_provenance(root / "tunnelling"), *lines, *words]


def _pours(root: Path, figure_runs: str = "*") -> tuple[list[str], dict]:
    reports = [(_read(p), p.parent) for p in sorted((root / "pour").glob("*/report.json"))] if (root / "pour").is_dir() else []
    reports = [(r, d) for r, d in reports if r]
    if not reports:
        return ["(missing: run `fluidmanip control pour`)"], {}
    reports.sort(key=lambda rd: (rd[0].get("closed_loop", False), bool(rd[0].get("settings", {}).get("calibrate")),
                                 rd[0]["target"], rd[0].get("predict_outflow", True)))
    lines = ["| target | layout | tilt / return rate (rad/frame) | loop | stage switch | fill in the learned model | "
             "fill in the ground truth | error (GT − target) | run |",
             "|---|---|---|---|---|---|---|---|---|"]
    curves = {}
    for r, d in reports:
        rule = "predicted outflow" if r.get("predict_outflow", True) else "measured fill (paper)"
        if r.get("closed_loop") and r.get("predict_outflow", True) and r.get("settings", {}).get("calibrate"):
            rule = "predicted outflow, calibrated on the measured flow"
        st = r.get("settings", {})
        if r.get("closed_loop") and st.get("calibrate") and "gain_window" in st:
            rule += f" (last {st['gain_window'] or 'all'} segments, gain ≤ {st['gain_range'][1]:g})"
        if r.get("predict_outflow", True) and st.get("split_switch"):
            rule += "; switch inside a segment"
        if r.get("settings", {}).get("tilt_weight", 1.0) == 0.0:
            rule += "; the paper's stage-1 cost alone"
        if r.get("projected"):
            rule += "; model with the crossing projection"
        loop = "closed (replans from the ground truth)" if r.get("closed_loop") else "open (plan in the model, replayed)"
        rates = ""
        if "max_rate" in st:
            tilt = st["max_rate"]
            back = st.get("return_rate") or tilt
            rates = " / ".join("no limit" if v is None or v == float("inf") else f"{v:g}" for v in (tilt, back))
        # Reports from before the layout seed was recorded all used the default layout, 0.
        lines.append(f"| {r['target']:.2f} | {r.get('scene_seed', 0)} | {rates} | {loop} | {rule} | {r['fill_model']:.3f} | {r['fill_ground_truth']:.3f} | "
                     f"{r['fill_ground_truth'] - r['target']:+.3f} | `pour/{d.name}` |")
        if (d / "controls.npz").is_file() and fnmatch.fnmatch(d.name, figure_runs):
            curves[d.name] = (r, np.load(d / "controls.npz"))
    return lines, curves


def _plot_pours(curves: dict, path: Path) -> Path | None:
    if not curves:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for i, (name, (r, z)) in enumerate(curves.items()):
        c = f"C{i % 10}"
        axes[0].plot(z["fill_model"], color=c, ls="--", lw=1.2)
        axes[0].plot(z["fill_ground_truth"], color=c, lw=1.8, label=f"{name} (target {r['target']:.2f})")
        axes[0].axhline(r["target"], color=c, ls=":", lw=0.8)
        axes[1].plot(np.degrees(z["angles"]), color=c, lw=1.5, label=name)
    axes[0].set(xlabel="frame", ylabel="fill level", title="fill: ground truth (solid), learned model (dashed)")
    axes[1].set(xlabel="frame", ylabel="jug tilt (degrees)", title="optimised tilt")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    with atomic_file(path, ".png") as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return path


def manipulation_page(root: Path, figure_runs: str = "*") -> Path:
    """Write ``root/README.md`` (and ``root/mpc_pours.png``) from the result files under ``root``.

    ``figure_runs``: glob over the ``root/pour/`` run folders drawn in the trajectory figure (all are tabulated).
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    pour_lines, curves = _pours(root, figure_runs)
    fig = _plot_pours(curves, root / "mpc_pours.png")
    parts = ["# Novel manipulations, failure cases and MPC pouring", "", *_provenance(root),
             "Generated by `fluidmanip report manipulation` from the files in this folder; the commands "
             "that produce them are in docs/protocols.md. Every table puts the learned models beside the "
             "trivial predictors (*static*: the liquid stays where it starts; *carried*: it moves rigidly with "
             "the kinematic object holding it; *ballistic*: free fall onto the floor, containers ignored) and "
             "the *chaos floor* (the ground truth against itself rerun from a frame 0 moved by 1 % of the "
             "spacing), where the result files have them.", "",
             "## Zero-shot novel manipulations", "", *_novel(root), "",
             "## Cement mixer", "", *_cement(root), "",
             "## Fast rotation (tunnelling)", "", *_tunnelling(root), "",
             "## MPC pouring", "", *_provenance(root / "pour"),
             "The trivial predictors have no part here: the runs are scored by the fill the ground truth reaches, "
             "not by a distance between trajectories.", "", *pour_lines, ""]
    if fig:
        parts += ["![MPC pours](mpc_pours.png)", ""]
    extra = root / "NOTES.md"
    if extra.is_file():
        parts += ["## Discussion", "", extra.read_text().strip(), ""]
    return write_text(root / "README.md", "\n".join(parts))
