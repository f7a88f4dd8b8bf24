"""Loading and validating user meshes, and mesh distance/ray queries on trimesh meshes.

Every rigid body in fluidmanip must be a closed, consistently outward-wound solid (``is_volume``)
in metres. :func:`validate_solid` enforces that for catalog meshes and for user files alike;
:func:`load_mesh` reads OBJ/STL/PLY files and, when the user opts in with a thin-shell thickness,
turns an open surface (a single-sheet cup, a scanned shell) into a real slab with :func:`thicken`
(see :mod:`fluidmanip.geometry.thicken`, whose public functions are re-exported here).

The queries (:func:`unsigned_distance`, :func:`signed_distance`, :func:`ray_distance`) run on
Warp's CPU device: they are exact triangle-mesh queries over a BVH
(:class:`~fluidmanip.geometry.query.BodyMesh`), fast enough for grids of a few million points.
Warp is imported on the first query, not when this module is imported.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from fluidmanip.errors import MeshError
from fluidmanip.geometry.thicken import grid_points, levelset_to_mesh, simplify_solid, thicken

__all__ = [
    "SUPPORTED_SUFFIXES",
    "load_mesh",
    "validate_solid",
    "unsigned_distance",
    "signed_distance",
    "ray_distance",
    "grid_points",
    "levelset_to_mesh",
    "simplify_solid",
    "thicken",
]

SUPPORTED_SUFFIXES = (".obj", ".stl", ".ply")

# Faces with an area below this fraction of (bounding-box diagonal)^2 count as degenerate.
_DEGENERATE_REL_AREA = 1e-14


def _query():
    """The query module, imported (with Warp) on first use."""
    from fluidmanip.geometry import query

    return query


def unsigned_distance(mesh: trimesh.Trimesh, points: np.ndarray, max_dist: float = 1.0) -> np.ndarray:
    """Distance (m) from each point ``[N, 3]`` to the nearest triangle of ``mesh``, clamped at ``max_dist``."""
    q = _query()
    return q.unsigned_distances(q.BodyMesh.from_trimesh(mesh), points, max_dist)


def signed_distance(mesh: trimesh.Trimesh, points: np.ndarray, max_dist: float = 1.0) -> np.ndarray:
    """Signed distance (m), negative inside the closed ``mesh``; magnitude clamped at ``max_dist``.

    Inside/outside is decided by ray-crossing parity, so it does not depend on the winding, but
    the mesh must be closed.
    """
    q = _query()
    return q.signed_distances(q.BodyMesh.from_trimesh(mesh), points, max_dist)


def ray_distance(mesh: trimesh.Trimesh, starts: np.ndarray, dirs: np.ndarray, max_t: float = 10.0) -> np.ndarray:
    """Distance (m) along each ray (``starts``, ``dirs`` ``[N, 3]``, any length) to its first hit; ``inf`` on a miss."""
    q = _query()
    return q.ray_distances(q.BodyMesh.from_trimesh(mesh), starts, dirs, max_t)


# ---------------------------------------------------------------------------------------------
# validation and loading


def _collapse_degenerate(mesh: trimesh.Trimesh) -> trimesh.Trimesh | None:
    """Collapse zero-area faces of a closed mesh (manifold3d does this on import); None if impossible."""
    import manifold3d

    m = mesh.copy()
    if not m.is_winding_consistent:
        trimesh.repair.fix_winding(m)
    man = manifold3d.Manifold(
        manifold3d.Mesh64(
            vert_properties=np.asarray(m.vertices, dtype=np.float64), tri_verts=np.asarray(m.faces, dtype=np.uint64)
        )
    )
    if man.status() != manifold3d.Error.NoError or man.is_empty():
        return None
    out = man.to_mesh64()
    r = trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts, dtype=np.int64), process=True)
    diag = float(np.linalg.norm(r.bounds[1] - r.bounds[0]))
    if not r.is_watertight or np.any(r.area_faces <= _DEGENERATE_REL_AREA * diag * diag):
        return None
    return r


def validate_solid(mesh: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    """Check and repair ``mesh`` into a valid rigid-body solid, or raise :class:`MeshError`.

    Returns a cleaned copy: vertices merged, zero-area faces removed or collapsed (keeping it closed),
    winding made consistent, normals outward (an inverted mesh is flipped). Raises when the mesh is
    empty, not finite, not watertight, or has no volume. ``name`` is used in the messages.
    """
    if mesh is None or len(getattr(mesh, "faces", ())) == 0 or len(mesh.vertices) == 0:
        raise MeshError(f"mesh '{name}' is empty (no triangles); check the file or the mesh builder")
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"mesh '{name}' has non-finite (NaN or inf) vertex coordinates; repair or re-export it")
    m = trimesh.Trimesh(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces), process=False)
    m.merge_vertices()
    m.update_faces(m.unique_faces())
    # faces with a repeated vertex index are safe to drop: they share no real edge
    f = m.faces
    m.update_faces((f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2]))
    m.remove_unreferenced_vertices()
    diag = float(np.linalg.norm(m.bounds[1] - m.bounds[0])) if len(m.vertices) else 0.0
    if len(m.faces) == 0 or diag <= 0.0:
        raise MeshError(f"mesh '{name}' is degenerate: all its faces have zero area; check the file or its units")
    degenerate = m.area_faces <= _DEGENERATE_REL_AREA * diag * diag
    if degenerate.all():
        raise MeshError(f"mesh '{name}' is degenerate: all its faces have zero area; check the file or its units")
    if degenerate.any():
        trial = m.copy()
        trial.update_faces(~degenerate)
        trial.remove_unreferenced_vertices()
        if not trial.is_watertight and m.is_watertight:
            trial = _collapse_degenerate(m)  # slivers between real faces: collapse them instead
        if trial is not None:
            m = trial
        else:
            raise MeshError(
                f"mesh '{name}' has {int(degenerate.sum())} zero-area (degenerate) faces that cannot be removed "
                "without opening holes; repair it (e.g. Blender: Mesh > Clean Up > Degenerate Dissolve)"
            )
    if not m.is_watertight:
        edges = trimesh.grouping.group_rows(m.edges_sorted, require_count=1)
        raise MeshError(
            f"mesh '{name}' is not watertight ({len(edges)} open edges); repair it into a closed solid, "
            "or opt in to thickening the surface into a solid with a thin-shell thickness in metres "
            "(load_mesh(..., thin_shell_thickness=...), or 'thin_shell' in a scene object)"
        )
    if not m.is_winding_consistent:
        trimesh.repair.fix_winding(m)
        if not m.is_winding_consistent:
            raise MeshError(
                f"mesh '{name}' has inconsistent face winding that could not be fixed (non-orientable?); "
                "repair it (recalculate normals) in a mesh editor"
            )
    vol = m.volume
    if not np.isfinite(vol) or abs(vol) <= 1e-12 * diag**3:
        raise MeshError(f"mesh '{name}' is degenerate: it encloses no volume; check the file or its units")
    if vol < 0:
        m.invert()
    if not m.is_volume:
        raise MeshError(f"mesh '{name}' is not a valid closed solid (self-touching or non-manifold); repair it")
    return m


def load_mesh(path, scale: float = 1.0, thin_shell_thickness: float | None = None) -> trimesh.Trimesh:
    """Load a user rigid-body mesh from an OBJ, STL or PLY file and validate it as a solid.

    Coordinates are multiplied by ``scale`` (use it to convert the file's units to metres). A mesh
    that is not watertight is rejected unless ``thin_shell_thickness`` (metres, after scaling) is
    given: then the surface is thickened into a solid slab of that thickness (:func:`thicken`); the
    option is ignored for a watertight mesh.
    The result is in the file's own frame, in metres; raises :class:`MeshError` when unusable.
    """
    p = Path(path)
    if not p.exists():
        raise MeshError(f"mesh file not found: {p}; check the path")
    if not p.is_file():
        raise MeshError(f"mesh path is not a file: {p}; give the path of an OBJ, STL or PLY file")
    suffix = p.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise MeshError(f"unsupported mesh format '{p.suffix}' for {p}; convert it to OBJ, STL or PLY")
    if not np.isfinite(scale) or scale <= 0:
        raise MeshError(f"mesh scale must be a positive number, got {scale!r}")
    if p.stat().st_size == 0:
        raise MeshError(f"mesh file is empty: {p}; re-export it")
    try:
        loaded = trimesh.load_mesh(str(p), file_type=suffix[1:], process=False)
    except Exception as e:  # trimesh raises many types on malformed input
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise MeshError(
            f"could not read mesh file {p} ({msg}); check that it is a valid {suffix[1:].upper()} file"
        ) from e
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        loaded = trimesh.util.concatenate(geoms) if geoms else None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(f"mesh file {p} contains no triangles; check that it is a triangle mesh (not a point cloud)")
    mesh = trimesh.Trimesh(
        np.asarray(loaded.vertices, dtype=np.float64) * scale, np.asarray(loaded.faces), process=True
    )
    if thin_shell_thickness is not None:
        probe = mesh.copy()
        probe.update_faces(probe.nondegenerate_faces(height=1e-12))
        if not probe.is_watertight:
            mesh = thicken(probe, float(thin_shell_thickness))
    return validate_solid(mesh, p.name)
