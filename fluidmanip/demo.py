"""`fluidmanip demo`: simulate one short pour with the ground truth and render it."""

from __future__ import annotations

import json
import time
from pathlib import Path

from fluidmanip.data.generate import generate
from fluidmanip.viz.episode import render_episode_file


def run_demo(out: Path, frames: int = 200, seed: int = 7) -> dict:
    """Writes ``out/pour.h5``, ``out/pour-00000.png`` and ``out/pour-00000.mp4``; returns timings."""
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    summary = generate("rotation", 1, seed, out / "pour.h5", frames=frames, progress=True)
    t1 = time.perf_counter()
    written = render_episode_file(out / "pour.h5", out, episode=0, video=True)
    t2 = time.perf_counter()
    report = {
        "particles": summary["particles"],
        "frames": frames,
        "ground_truth_ms_per_frame": summary["ms_per_frame"],
        "simulate_s": round(t1 - t0, 1),
        "render_s": round(t2 - t1, 1),
        "files": [str(w) for w in written],
    }
    print(json.dumps(report, indent=2))
    return report
