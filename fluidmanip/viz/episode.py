"""Rendering episodes stored in HDF5 files (ground truth or rollouts)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fluidmanip.data.episodes import Episode, EpisodeFile
from fluidmanip.viz.render import RenderObject, render_snapshots, render_video


def episode_objects(ep: Episode) -> list[RenderObject]:
    """One :class:`RenderObject` per object of ``ep`` with its poses ``[T, 7]``."""
    out = []
    for k, o in enumerate(ep.objects):
        v, f = ep.mesh_of(k)
        out.append(RenderObject(name=o.name, vertices=v, faces=f, poses=ep.poses[:, k], is_floor=o.plane))
    return out


def snapshot_frames(frames: int, count: int = 5) -> list[int]:
    return sorted({int(round(x)) for x in np.linspace(0, frames - 1, count)})


def render_episode_file(path: str | Path, out_dir: str | Path, episode: int = 0, video: bool = False,
                        frames: list[int] | None = None, stride: int = 2) -> list[Path]:
    """Render episode ``episode`` (position in the file) to ``out_dir``: a PNG of snapshots, optionally an mp4."""
    out_dir = Path(out_dir)
    with EpisodeFile(path) as ef:
        ep = ef.load(episode)
    objects = episode_objects(ep)
    panels = [("ground truth", ep.positions)]
    frames = frames or snapshot_frames(len(ep.positions))
    stem = f"{Path(path).stem}-{ep.name}"
    written = [out_dir / f"{stem}.png"]
    render_snapshots(written[0], panels, objects, frames)
    if video:
        written.append(out_dir / f"{stem}.mp4")
        render_video(written[1], panels, objects, stride=stride)
    return written
