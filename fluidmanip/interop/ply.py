"""Per-frame PLY export (Blender, MeshLab, Open3D), written with plyfile.

Layout, one folder per episode::

    OUT/<episode>/particles_<t:05d>.ply   binary little-endian; element vertex [N] with float32
                                           x, y, z (m, world frame), vx, vy, vz and speed (m/s)
    OUT/<episode>/objects_<t:05d>.ply     every object's mesh posed at frame t: element vertex
                                           (float64 x, y, z) and element face (vertex_indices,
                                           int32 object = index into object_names)
    OUT/<episode>/episode.json            dt, spacing, frames written, object names (index order)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from plyfile import PlyData, PlyElement

from fluidmanip.interop.frames import particle_frame, posed_objects, write_episode_json

_PARTICLE_DTYPE = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("vx", "<f4"), ("vy", "<f4"), ("vz", "<f4"),
                   ("speed", "<f4")]


def particle_element(pos: np.ndarray, vel: np.ndarray) -> PlyElement:
    rec = np.empty(len(pos), dtype=_PARTICLE_DTYPE)
    for i, c in enumerate("xyz"):
        rec[c] = pos[:, i]
        rec["v" + c] = vel[:, i]
    rec["speed"] = np.linalg.norm(vel, axis=1)
    return PlyElement.describe(rec, "vertex")


def mesh_elements(vertices: np.ndarray, faces: np.ndarray, owner: np.ndarray) -> list[PlyElement]:
    v = np.empty(len(vertices), dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8")])
    v["x"], v["y"], v["z"] = vertices.T
    f = np.empty(len(faces), dtype=[("vertex_indices", "<i4", (3,)), ("object", "<i4")])
    f["vertex_indices"] = faces
    f["object"] = owner
    return [PlyElement.describe(v, "vertex"), PlyElement.describe(f, "face")]


def export_episode(ep, reader, frames: list[int], dt: float, spacing: float, out: Path) -> None:
    """Write the frames ``frames`` of one episode into the folder ``out`` (see the module doc)."""
    out.mkdir(parents=True, exist_ok=True)
    for t in frames:
        pos, vel = particle_frame(reader, t, dt)
        PlyData([particle_element(pos, vel)], text=False, byte_order="<").write(str(out / f"particles_{t:05d}.ply"))
        posed = posed_objects(ep, t)
        PlyData(mesh_elements(posed.vertices, posed.faces, posed.object_index), text=False,
                byte_order="<").write(str(out / f"objects_{t:05d}.ply"))
    write_episode_json(out, ep, frames, dt, spacing)
