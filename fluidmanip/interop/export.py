"""``fluidmanip export``: episode or rollout files to other tools' formats.

| format | writes | read back with |
| --- | --- | --- |
| ``vtk`` | ``OUT/<episode>/particles_<t>.vtu``, ``objects_<t>.vtu``, ``*.pvd`` (:mod:`.vtk`) | ParaView, ``meshio.read`` |
| ``ply`` | ``OUT/<episode>/particles_<t>.ply``, ``objects_<t>.ply`` (:mod:`.ply`) | Blender, MeshLab, ``plyfile`` |
| ``npz`` | ``OUT/<file stem>.npz``, every episode (:mod:`.npz`) | ``numpy.load`` |
| ``lagrangebench`` | ``OUT/<split>.h5`` + ``OUT/metadata.json`` (:mod:`.lagrangebench`) | LagrangeBench's ``H5Dataset`` |

The per-frame formats write a new folder ``OUT`` (it must not exist or be empty) through a
temporary sibling renamed at the end; ``npz`` and ``lagrangebench`` write each file through a
temporary name. An interrupted export leaves nothing half written.
"""

from __future__ import annotations

from pathlib import Path

from fluidmanip.atomic import atomic_dir
from fluidmanip.data.trajectories import TrajectoryFile
from fluidmanip.errors import FluidmanipError
from fluidmanip.interop import lagrangebench, npz, ply, vtk
from fluidmanip.interop.frames import frame_indices

FORMATS = ("vtk", "ply", "npz", "lagrangebench")
_PER_FRAME = {"vtk": vtk.export_episode, "ply": ply.export_episode}


def export(path: str | Path, fmt: str, out: str | Path, episodes: list[int] | None = None, stride: int = 1,
           frames: int | None = None, predicted: bool = False, split: str = "train",
           radius: float | None = None) -> list[Path]:
    """Export episodes (positions in the file; default all) of ``path`` as ``fmt`` into ``out``.

    ``stride`` / ``frames`` keep every ``stride``-th of the first ``frames`` frames. ``predicted``
    exports a rollout file's predictions instead of its ground truth. ``split`` and ``radius``
    (m; default 1.8 spacings) apply to ``lagrangebench``. Returns the written folders or files.
    """
    if fmt not in FORMATS:
        raise FluidmanipError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}")
    out = Path(out)
    with TrajectoryFile(path) as tf:
        if predicted and not tf.is_rollout:
            raise FluidmanipError(f"--predicted needs a rollout file (`fluidmanip rollout`); {tf.path} is an episode file")
        names = [tf.name_of(int(i)) for i in episodes] if episodes else list(tf.names)
        frame_indices(1, stride, frames)  # argument errors before anything is written

        def frames_of(ep) -> list[int]:
            return frame_indices(ep.frames, stride, frames)

        if fmt in _PER_FRAME:
            with atomic_dir(out) as tmp:
                for name in names:
                    ep = tf.episode(name)
                    _PER_FRAME[fmt](ep, ep.reader(predicted=predicted), frames_of(ep), tf.dt, tf.spacing, tmp / name)
            return [out / name for name in names]
        if fmt == "npz":
            return [npz.export_file(tf, names, frames_of, out / f"{tf.path.stem}.npz", predicted_only=predicted)]
        if out.exists() and not out.is_dir():
            raise FluidmanipError(f"{out} exists and is not a folder; choose another --out")
        return lagrangebench.export_split(tf, names, frames_of, out, split=split, radius=radius, predicted=predicted)
