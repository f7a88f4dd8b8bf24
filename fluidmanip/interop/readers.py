"""Other solvers' per-frame particle files: finding a series in a folder and reading one frame.

A *series* is a set of files in one folder whose names differ only in their last number, the
frame number: ``ParticleData_Fluid_12.vtk`` is frame 12 of the series ``ParticleData_Fluid_#.vtk``
(SPlisHSPlasH's VTK exporter writes ``<output>/vtk/ParticleData_<fluid id>_<frame>.vtk``), and
``frame_0003.ply`` frame 3 of ``frame_#.ply``. A folder holding several series (two fluid phases)
needs a ``pattern`` (a glob on the file names) to pick one.

Readable files: ``.ply`` (plyfile: element ``vertex`` with ``x, y, z``), ``.vtk`` (legacy, ASCII
or binary) and ``.vtu`` (XML), both through meshio's format readers. A per-particle integer array
named ``id``, ``ids``, ``particle_id`` or ``particleId`` (SPlisHSPlasH writes ``id``) gives each
particle's identity: solvers that re-sort particles for their neighbour search write them in a
different order every frame, and the importer puts them back in the order of their ids.
"""

from __future__ import annotations

import fnmatch
import re
from dataclasses import dataclass
from pathlib import Path

import meshio
import numpy as np
from plyfile import PlyData, PlyParseError

from fluidmanip.errors import DataError

SUFFIXES = (".ply", ".vtk", ".vtu")
ID_FIELDS = ("id", "ids", "particle_id", "particleId")
_LAST_NUMBER = re.compile(r"(\d+)(?!.*\d)")


@dataclass(frozen=True)
class ParticleFrame:
    points: np.ndarray  # [N, 3] float64, the solver's units and axes
    ids: np.ndarray | None  # [N] int64 particle identities, or None when the file has none


def series_key(path: Path) -> tuple[str, int]:
    """``(series name with '#' for the frame number, frame number)``; DataError if the name has no number."""
    m = _LAST_NUMBER.search(path.stem)
    if m is None:
        raise DataError(f"{path.name} has no frame number in its name")
    return path.stem[: m.start()] + "#" + path.stem[m.end():] + path.suffix.lower(), int(m.group(1))


def list_frames(folder: str | Path, pattern: str | None = None) -> list[Path]:
    """The files of the one particle series in ``folder`` (or its ``vtk/`` subfolder), in frame order."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder} is not a folder of per-frame particle files")

    def candidates(d: Path) -> list[Path]:
        return [p for p in sorted(d.iterdir()) if p.is_file() and p.suffix.lower() in SUFFIXES
                and (pattern is None or fnmatch.fnmatch(p.name, pattern))]

    files = candidates(folder)
    if not files and (folder / "vtk").is_dir():  # a SPlisHSPlasH output folder
        files = candidates(folder / "vtk")
    if not files:
        what = f"matching {pattern!r} " if pattern else ""
        raise DataError(f"{folder} holds no particle files {what}({', '.join(SUFFIXES)})")
    series: dict[str, list[tuple[int, Path]]] = {}
    for p in files:
        key, number = series_key(p)
        series.setdefault(key, []).append((number, p))
    if len(series) > 1:
        names = ", ".join(sorted(series)[:4]) + (", ..." if len(series) > 4 else "")
        raise DataError(f"{folder} holds {len(series)} particle series ({names}); pick one with --pattern, e.g. "
                        f"--pattern '{sorted(series)[0].replace('#', '*')}'")
    (key, numbered), = series.items()
    numbered.sort()
    numbers = [n for n, _ in numbered]
    if len(set(numbers)) != len(numbers):
        dup = sorted({n for n in numbers if numbers.count(n) > 1})[0]
        raise DataError(f"{folder}: frame {dup} of {key} appears twice (zero-padded and not?)")
    return [p for _, p in numbered]


def _ids_from(fields: dict, n: int, path: Path) -> np.ndarray | None:
    for name in ID_FIELDS:
        if name in fields:
            ids = np.asarray(fields[name]).reshape(-1)
            if len(ids) != n or not np.issubdtype(ids.dtype, np.number):
                raise DataError(f"{path.name}: field {name!r} has {len(ids)} values for {n} particles")
            if np.issubdtype(ids.dtype, np.floating) and not np.all(ids == np.round(ids)):
                raise DataError(f"{path.name}: field {name!r} holds non-integer particle ids")
            return ids.astype(np.int64)
    return None


def _read_ply(path: Path) -> ParticleFrame:
    try:
        data = PlyData.read(str(path))
    except (PlyParseError, ValueError, OSError, EOFError) as exc:
        raise DataError(f"{path.name} is not a readable PLY file ({exc})") from None
    if "vertex" not in data:
        raise DataError(f"{path.name} has no 'vertex' element (particles)")
    v = data["vertex"].data
    missing = [c for c in "xyz" if c not in v.dtype.names]
    if missing:
        raise DataError(f"{path.name}: vertex element lacks {', '.join(missing)}")
    points = np.stack([np.asarray(v[c], np.float64) for c in "xyz"], axis=1)
    return ParticleFrame(points, _ids_from({k: v[k] for k in v.dtype.names}, len(points), path))


def _read_meshio(path: Path) -> ParticleFrame:
    # The format's own reader: meshio.read() prints and calls sys.exit on a file it cannot read.
    reader = meshio.vtu.read if path.suffix.lower() == ".vtu" else meshio.vtk.read
    try:
        mesh = reader(str(path))
    except Exception as exc:  # meshio raises many kinds (ReadError, ValueError, struct errors) on bad files
        raise DataError(f"{path.name} is not a readable VTK file ({type(exc).__name__}: {exc})") from None
    points = np.asarray(mesh.points, np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise DataError(f"{path.name}: points have shape {points.shape}, expected [N, 3]")
    if points.shape[1] == 2:
        raise DataError(f"{path.name} holds 2-D points; fluidmanip episodes are 3-D")
    return ParticleFrame(points, _ids_from(mesh.point_data, len(points), path))


def read_frame(path: str | Path) -> ParticleFrame:
    """The particles of one file (see the module doc for the formats)."""
    path = Path(path)
    frame = _read_ply(path) if path.suffix.lower() == ".ply" else _read_meshio(path)
    if len(frame.points) == 0:
        raise DataError(f"{path.name} holds no particles")
    if not np.all(np.isfinite(frame.points)):
        raise DataError(f"{path.name} holds non-finite particle positions")
    return frame
