"""Per-frame VTK export (ParaView), written with meshio.

Layout, one folder per episode::

    OUT/<episode>/particles_<t:05d>.vtu   unstructured grid: N points, one VTK_VERTEX cell each;
                                           point data velocity [N, 3] (m/s) and speed [N] (m/s)
    OUT/<episode>/objects_<t:05d>.vtu     every object's mesh posed at frame t (world frame, m):
                                           triangles, cell data object [F] (index into object_names)
    OUT/<episode>/particles.pvd           ParaView collections: the files above with their time
    OUT/<episode>/objects.pvd              (t * dt seconds), so ParaView plays them in real time
    OUT/<episode>/episode.json            dt, spacing, frames written, object names (index order)

Files are XML VTK (``.vtu``, binary, zlib-compressed); ``meshio.read`` and ParaView read them.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np

from fluidmanip.interop.frames import particle_frame, posed_objects, write_episode_json


def write_pvd(path: Path, entries: list[tuple[float, str]]) -> None:
    """A ParaView collection: ``(time in s, file name relative to the .pvd)`` per frame."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for time, name in entries:
        ET.SubElement(coll, "DataSet", timestep=repr(float(time)), group="", part="0", file=name)
    ET.ElementTree(root).write(path, xml_declaration=True, encoding="utf-8")


def read_pvd(path: Path) -> list[tuple[float, str]]:
    """``(time, file)`` entries of a ParaView collection file."""
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


def export_episode(ep, reader, frames: list[int], dt: float, spacing: float, out: Path) -> None:
    """Write the frames ``frames`` of one episode into the folder ``out`` (see the module doc)."""
    out.mkdir(parents=True, exist_ok=True)
    particles, objects = [], []
    n = reader.particles
    vertex_cells = [("vertex", np.arange(n, dtype=np.int64)[:, None])]
    for t in frames:
        pos, vel = particle_frame(reader, t, dt)
        name = f"particles_{t:05d}.vtu"
        mesh = meshio.Mesh(pos, vertex_cells, point_data={"velocity": vel, "speed": np.linalg.norm(vel, axis=1)})
        meshio.write(out / name, mesh, file_format="vtu", binary=True, compression="zlib")
        particles.append((t * dt, name))
        posed = posed_objects(ep, t)
        name = f"objects_{t:05d}.vtu"
        mesh = meshio.Mesh(posed.vertices, [("triangle", posed.faces)], cell_data={"object": [posed.object_index]})
        meshio.write(out / name, mesh, file_format="vtu", binary=True, compression="zlib")
        objects.append((t * dt, name))
    write_pvd(out / "particles.pvd", particles)
    write_pvd(out / "objects.pvd", objects)
    write_episode_json(out, ep, frames, dt, spacing)
