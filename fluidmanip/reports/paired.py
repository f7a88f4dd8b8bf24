"""Paired per-episode differences between two models of a suite, with bootstrap intervals.

Both models roll out the same test episodes, so the per-episode difference ``a - b`` removes the spread
between episodes (a hard pour is hard for both). The 95 % interval of its mean comes from resampling the
episodes with replacement (percentile bootstrap); pooled rows resample within each set (stratified), so every
set keeps its number of episodes in every resample. Rows come from
:func:`fluidmanip.experiments.suite.summarize` (``chamfer_mm_episodes``, ``leak_episodes``,
``curves_episodes``: one entry per episode, in the test set's order).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fluidmanip.atomic import atomic_file

RESAMPLES = 10000  # bootstrap resamples of every interval
LEVEL = 0.95  # the intervals' coverage


def bootstrap_mean(strata: list[np.ndarray], resamples: int = RESAMPLES, seed: int = 0,
                   level: float = LEVEL) -> tuple[float, float, float]:
    """``(mean, low, high)``: the mean over all values of ``strata`` (one array ``[n_s]`` or ``[n_s, T]`` per
    stratum) and its percentile-bootstrap interval, episodes drawn with replacement within each stratum.
    With ``[n_s, T]`` arrays the three are ``[T]`` curves (one interval per frame)."""
    rng = np.random.default_rng(seed)
    values = np.concatenate([np.asarray(s, float) for s in strata])
    means = np.zeros((resamples,) + values.shape[1:])
    total = sum(len(s) for s in strata)
    for s in strata:
        s = np.asarray(s, float)
        pick = rng.integers(0, len(s), size=(resamples, len(s)))
        means += s[pick].sum(1)
    means /= total
    tail = 100 * (1 - level) / 2
    return values.mean(0), np.percentile(means, tail, axis=0), np.percentile(means, 100 - tail, axis=0)


def _episodes(summary: dict, model: str, name: str, key: str) -> np.ndarray | None:
    row = summary.get(model, {}).get(name, {})
    return None if key not in row else np.asarray(row[key], float)


def paired_rows(summary: dict, a: str, b: str, sets: list[str], groups: dict[str, list[str]] | None = None,
                seed: int = 0) -> list[dict]:
    """One row per set in ``sets`` (then per group of sets in ``groups``, pooled) that both models rolled out on
    the same number of episodes: mean Chamfer of each (mm), the mean paired difference ``a - b`` and its interval,
    the episodes where ``a`` is closer, the mean leak fractions at the last frame, and the mean shares of the liquid
    that crossed a mesh wall during the rollout (tunnelling)."""
    per_set = {}
    for name in sets:
        ca, cb = _episodes(summary, a, name, "chamfer_mm_episodes"), _episodes(summary, b, name, "chamfer_mm_episodes")
        if ca is None or cb is None or len(ca) != len(cb) or len(ca) == 0:
            continue
        extra = []
        for key in ("leak_episodes", "crossed_episodes"):
            for m, c in ((a, ca), (b, cb)):
                v = _episodes(summary, m, name, key)
                extra.append(v if v is not None and len(v) == len(c) else np.full(len(c), np.nan))
        per_set[name] = (ca, cb, *extra)
    rows = []
    for label, members in [(n, [n]) for n in per_set] + list((groups or {}).items()):
        members = [m for m in members if m in per_set]
        if not members or (label not in per_set and len(members) < 2):
            continue
        diffs = [per_set[m][0] - per_set[m][1] for m in members]
        mean, low, high = bootstrap_mean(diffs, seed=seed)
        ca = np.concatenate([per_set[m][0] for m in members])
        cb = np.concatenate([per_set[m][1] for m in members])
        rows.append({"set": label, "pooled": label not in per_set, "episodes": len(ca),
                     "a_mm": float(ca.mean()), "b_mm": float(cb.mean()), "diff_mm": float(mean),
                     "low_mm": float(low), "high_mm": float(high), "a_closer": int((ca < cb).sum()),
                     "a_leak": _mean([per_set[m][2] for m in members]), "b_leak": _mean([per_set[m][3] for m in members]),
                     "a_crossed": _mean([per_set[m][4] for m in members]),
                     "b_crossed": _mean([per_set[m][5] for m in members])})
    return rows


def _mean(parts: list[np.ndarray]) -> float:
    """The mean of the finite values of ``parts``; nan when there are none (rows that predate a measure)."""
    v = np.concatenate(parts)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def verdict(row: dict, a: str, b: str) -> str:
    """In words: which model is closer, or that the interval contains 0."""
    if row["high_mm"] < 0:
        return f"{a} closer"
    if row["low_mm"] > 0:
        return f"{b} closer"
    return "not resolved"


def paired_table(rows: list[dict], a: str, b: str) -> str:
    """Markdown: per set and pooled group, both means, the paired difference with its interval, the episodes
    where ``a`` is closer, the leak fractions, the shares that crossed a wall, and the verdict."""
    pct = int(round(100 * LEVEL))
    lines = [f"| set | episodes | {a} mm | {b} mm | {a} − {b} mm | {pct} % interval | {a} closer in | "
             f"leaked {a} / {b} | crossed a wall {a} / {b} | verdict |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        name = f"**{r['set']}** (pooled)" if r["pooled"] else r["set"]
        lines.append(f"| {name} | {r['episodes']} | {r['a_mm']:.1f} | {r['b_mm']:.1f} | {r['diff_mm']:+.1f} | "
                     f"[{r['low_mm']:+.1f}, {r['high_mm']:+.1f}] | {r['a_closer']} of {r['episodes']} | "
                     f"{100 * r['a_leak']:.1f} % / {100 * r['b_leak']:.1f} % | "
                     f"{100 * r['a_crossed']:.1f} % / {100 * r['b_crossed']:.1f} % | {verdict(r, a, b)} |")
    return "\n".join(lines) + "\n"


def divergence(summary: dict, a: str, b: str, name: str, first: int) -> tuple[int, int] | None:
    """``(episode, frame)`` where ``a`` and ``b`` differ most on set ``name``: the episode with the largest
    absolute difference of mean Chamfer, and its frame (at or after ``first``) of the largest absolute
    difference of the step-wise curves; None without both models' curves."""
    ca, cb = _episodes(summary, a, name, "curves_episodes"), _episodes(summary, b, name, "curves_episodes")
    if ca is None or cb is None or ca.shape != cb.shape or ca.shape[1] <= first:
        return None
    d = np.abs(ca[:, first:] - cb[:, first:])
    episode = int(np.argmax(np.abs((ca[:, first:] - cb[:, first:]).mean(1))))
    return episode, first + int(np.argmax(d[episode]))


def snapshot_frames(frame: int, first: int, last: int) -> list[int]:
    """Five frames that show the run-up to ``frame``, the frame itself and what follows, from ``first`` to ``last``."""
    picks = [first, (first + frame) // 2, frame, (frame + last) // 2, last]
    return sorted({min(max(int(p), first), last) for p in picks})


def paired_figure(summary: dict, a: str, b: str, sets: list[str], first: int, path: Path) -> Path | None:
    """Per set, the mean over episodes of the step-wise Chamfer difference ``a - b`` (mm) with its per-frame
    bootstrap interval; None when no set has both models' curves."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    panels = [(n, _episodes(summary, a, n, "curves_episodes"), _episodes(summary, b, n, "curves_episodes")) for n in sets]
    panels = [(n, ca, cb) for n, ca, cb in panels if ca is not None and cb is not None and ca.shape == cb.shape]
    if not panels:
        return None
    cols = min(3, len(panels))
    rows = int(np.ceil(len(panels) / cols))
    fig = Figure(figsize=(4.2 * cols, 3.0 * rows), dpi=130)
    FigureCanvasAgg(fig)
    for i, (name, ca, cb) in enumerate(panels):
        ax = fig.add_subplot(rows, cols, i + 1)
        mean, low, high = bootstrap_mean([ca[:, first:] - cb[:, first:]], resamples=2000)
        t = np.arange(first, ca.shape[1])
        ax.plot(t, mean, lw=1.4, color="C0")
        ax.fill_between(t, low, high, color="C0", alpha=0.25, lw=0)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_title(f"{name}: {a} − {b}", fontsize=10)
        ax.set_xlabel("frame")
        ax.set_ylabel("Chamfer difference (mm)")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_file(path, ".png") as tmp:
        fig.savefig(tmp)
    return path
