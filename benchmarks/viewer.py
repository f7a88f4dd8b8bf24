"""Viewer responsiveness at 16K particles x 415 frames: server-side frame cost, memory, and the browser.

A synthetic rollout file (a sloshing block of liquid, gzip-chunked as generated files are; truth
and prediction, so both clouds are drawn side by side) is written to a temporary folder, then:

- start-up: opening the files, the colour scale's sampling and the first frame (s);
- per-frame cost of ``ViewerApp.show`` (read the frame, speeds, colours, queue the updates), for
  sequential playback and for random seeks (ms: mean, p50, p95);
- bytes sent per frame and the server's resident memory after visiting every frame (the whole
  trajectory is never held, let alone sent);
- the background Chamfer curve's time to finish;
- with headless Chromium (skipped without it): time until particles are on screen, the page's
  animation-frame rate during playback, and the time from a key press on the frame slider to a
  changed picture (polled by screenshots, so it includes one screenshot's time).

JSON + a printed table::

    python benchmarks/viewer.py [--particles 16000] [--frames 415] [--out benchmarks/results/viewer.json]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import h5py  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from fluidmanip.atomic import atomic_file  # noqa: E402
from fluidmanip.data import episodes  # noqa: E402
from fluidmanip.data.trajectories import ROLLOUT_FORMAT  # noqa: E402
from fluidmanip.viewer.browser import (browser_unavailable, headless_page, particle_mask, scene_region,  # noqa: E402
                                       screenshot, wait_for)
from fluidmanip.viewer.serve import running_viewer  # noqa: E402

DT = 1.0 / 60.0


def write_rollout(path: Path, particles: int, frames: int, spacing: float = 0.003) -> None:
    """A block of ``particles`` sloshing in a box for ``frames`` frames; the prediction lags it."""
    side = int(np.ceil(particles ** (1 / 3)))
    g = np.arange(side) * spacing
    block = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)[:particles] - [0.04, 0.04, -0.01]
    t = np.arange(frames) * DT
    box = trimesh.creation.box([0.12, 0.12, 0.12])
    box.apply_translation([0, 0, 0.06])
    objects = [episodes.ObjectInfo("box", "box", True, False)]
    meshes = {"box": (np.asarray(box.vertices, np.float32), np.asarray(box.faces, np.int32))}
    poses = np.zeros((frames, 1, 7))
    poses[:, 0, 6] = 1.0
    poses[:, 0, 0] = 0.01 * np.sin(2 * np.pi * 0.5 * t)
    rng = np.random.default_rng(0)
    phase = rng.uniform(0, 2 * np.pi, particles)
    with h5py.File(path, "w") as f:
        episodes.write_root(f, {"scene": "viewer-benchmark", "dt": DT, "spacing": spacing, "gravity": np.array([0, 0, -9.81]),
                         "solver": {}, "generator": {"kind": "benchmark"}})
        f.attrs["format"] = ROLLOUT_FORMAT
        pos = np.empty((frames, particles, 3), np.float32)
        for i, ti in enumerate(t):
            wave = 0.01 * np.sin(2 * np.pi * 0.5 * ti + phase)[:, None] * [1.0, 0.3, 0.5]
            pos[i] = block + wave + poses[i, 0, :3]
        episodes.write_episode(f, 0, pos, poses, objects, meshes, {"seed": 0})
        lag = np.linspace(0, 0.01, frames, dtype=np.float32)[:, None, None]
        f["episodes/00000"].create_dataset("predicted", data=pos + lag, compression="gzip", compression_opts=1,
                                           shuffle=True, chunks=(16, particles, 3))


def stats_ms(samples: list[float]) -> dict:
    a = 1000.0 * np.asarray(samples)
    return {"mean": float(a.mean()), "p50": float(np.percentile(a, 50)), "p95": float(np.percentile(a, 95))}


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def server_side(path: Path, frames: int, seeks: int) -> dict:
    t0 = time.perf_counter()
    with running_viewer(path, port=0) as (app, _):
        startup = time.perf_counter() - t0
        rss0 = rss_mb()
        seq = []
        for t in range(1, frames):
            s = time.perf_counter()
            app.show(t)
            seq.append(time.perf_counter() - s)
        rng = np.random.default_rng(1)
        rand = []
        for t in rng.integers(0, frames, seeks):
            s = time.perf_counter()
            app.show(int(t), force=True)
            rand.append(time.perf_counter() - s)
        rss1 = rss_mb()
        end = time.monotonic() + 600
        while not app.curve.done and time.monotonic() < end:
            time.sleep(0.1)
        chamfer_s = time.perf_counter() - t0 - startup
        n = app.truth.particles
    return {"startup_s": startup, "show_sequential_ms": stats_ms(seq), "show_random_seek_ms": stats_ms(rand),
            "bytes_per_frame": 2 * n * (3 * 2 + 3), "rss_before_mb": rss0, "rss_after_all_frames_mb": rss1,
            "trajectory_mb": 2 * frames * n * 12 / 1e6, "chamfer_curve_s_after_startup": chamfer_s,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


# The page's requestAnimationFrame rate over 5 s (how often the browser could redraw).
_RAF_RATE = ("() => new Promise(r => { let n = 0; const t0 = performance.now();"
             " function f() { n++; if (performance.now() - t0 < 5000) requestAnimationFrame(f);"
             " else r(n / 5); } requestAnimationFrame(f); })")


def browser_side(path: Path) -> dict:
    why = browser_unavailable()
    if why:
        return {"skipped": why}
    with running_viewer(path, port=0) as (app, url):
        t0 = time.perf_counter()
        with headless_page(url, 1280, 800, timeout_s=300) as page:
            _, ok = wait_for(page, lambda im: particle_mask(scene_region(im)).mean() > 1e-3, 300)
            first = time.perf_counter() - t0
            page.wait_for_timeout(3000)
            idle_fps = page.evaluate(_RAF_RATE)
            shown = []
            show = app.show
            app.show = lambda t, force=False: (shown.append(t), show(t, force))  # count the frames sent
            app.set_playing(True)
            play_fps = page.evaluate(_RAF_RATE)
            app.set_playing(False)
            app.show = show
            app.slider.value = 0
            page.wait_for_timeout(1500)
            before = particle_mask(scene_region(screenshot(page)))
            page.get_by_role("slider").first.focus()
            s = time.perf_counter()
            page.keyboard.press("End")
            _, changed = wait_for(page, lambda im: (particle_mask(scene_region(im)) != before).mean() > 1e-3, 60, 0.02)
            latency = time.perf_counter() - s
    return {"first_particles_on_screen_s": first if ok else None, "page_fps_idle": idle_fps,
            "page_fps_during_playback": play_fps, "frames_sent_per_s_during_playback": len(shown) / 5.0,
            "slider_to_changed_picture_s": latency if changed else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=16000)
    ap.add_argument("--frames", type=int, default=415)
    ap.add_argument("--seeks", type=int, default=100)
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/viewer.json"))
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "rollout.h5"
        t0 = time.perf_counter()
        write_rollout(path, args.particles, args.frames)
        result = {"particles": args.particles, "frames": args.frames, "file_mb": path.stat().st_size / 1e6,
                  "write_s": time.perf_counter() - t0, "cpu_count": os.cpu_count(),
                  "load_average_1min_at_start": os.getloadavg()[0]}
        result["server"] = server_side(path, args.frames, args.seeks)
        result["browser"] = {"skipped": "--no-browser"} if args.no_browser else browser_side(path)
    result["load_average_1min_at_end"] = os.getloadavg()[0]  # other work on the machine slows every number
    with atomic_file(args.out, ".json") as tmp:
        tmp.write_text(json.dumps(result, indent=1))
    s, b = result["server"], result["browser"]
    print(f"{args.particles} particles x {args.frames} frames (truth + prediction), file {result['file_mb']:.0f} MB; "
          f"load average {result['load_average_1min_at_start']:.1f} -> {result['load_average_1min_at_end']:.1f} "
          f"on {result['cpu_count']} cores")
    print(f"  start-up                         {s['startup_s']:.2f} s")
    for k in ("show_sequential_ms", "show_random_seek_ms"):
        print(f"  {k:32s} mean {s[k]['mean']:.1f}  p50 {s[k]['p50']:.1f}  p95 {s[k]['p95']:.1f} ms")
    print(f"  bytes per frame                  {s['bytes_per_frame'] / 1e3:.0f} kB")
    print(f"  server RSS before / after all    {s['rss_before_mb']:.0f} / {s['rss_after_all_frames_mb']:.0f} MB "
          f"(trajectories: {s['trajectory_mb']:.0f} MB)")
    print(f"  Chamfer curve complete after     {s['chamfer_curve_s_after_startup']:.1f} s")
    for k, v in b.items():
        print(f"  browser {k:24s} {v if isinstance(v, str) or v is None else f'{v:.2f}'}")


if __name__ == "__main__":
    main()
