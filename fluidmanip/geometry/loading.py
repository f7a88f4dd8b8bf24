"""Loading and validating user meshes, thin-shell thickening, and mesh distance/ray queries.

Every rigid body in fluidmanip must be a closed, consistently outward-wound solid (``is_volume``)
in metres. :func:`validate_solid` enforces that for catalog meshes and for user files alike;
:func:`load_mesh` reads OBJ/STL/PLY files and, when the user opts in with a thin-shell thickness,
turns an open surface (a single-sheet cup, a scanned shell) into a real slab with :func:`thicken`.

The queries (:func:`unsigned_distance`, :func:`signed_distance`, :func:`ray_distance`) run on
Warp's CPU device: they are exact triangle-mesh queries over a BVH, fast enough for grids of a few
million points.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from fluidmanip.errors import MeshError

SUPPORTED_SUFFIXES = (".obj", ".stl", ".ply")

# Faces with an area below this fraction of (bounding-box diagonal)^2 count as degenerate.
_DEGENERATE_REL_AREA = 1e-14
# Largest grid (points) that thicken() builds before refusing.
_MAX_GRID_POINTS = 8_000_000

_wp = None
_kernels = None


def _warp():
    """Import and initialise Warp once; define the query kernels on first use."""
    global _wp, _kernels
    if _kernels is not None:
        return _wp, _kernels
    import warp as wp

    from fluidmanip.warp_init import init

    init()

    @wp.kernel
    def udf_kernel(mesh: wp.uint64, pts: wp.array(dtype=wp.vec3), max_dist: float, out: wp.array(dtype=float)):
        tid = wp.tid()
        p = pts[tid]
        q = wp.mesh_query_point_no_sign(mesh, p, max_dist)
        d = max_dist
        if q.result:
            d = wp.length(p - wp.mesh_eval_position(mesh, q.face, q.u, q.v))
        out[tid] = d

    @wp.kernel
    def sdf_kernel(mesh: wp.uint64, pts: wp.array(dtype=wp.vec3), max_dist: float, out: wp.array(dtype=float)):
        tid = wp.tid()
        p = pts[tid]
        q = wp.mesh_query_point_sign_parity(mesh, p, max_dist, 3, 0.1)
        d = max_dist
        s = 1.0
        if q.result:
            d = wp.length(p - wp.mesh_eval_position(mesh, q.face, q.u, q.v))
            s = q.sign
        else:
            # beyond max_dist: still classify inside/outside by ray parity
            cnt = wp.mesh_query_ray_count_intersections(mesh, p, wp.normalize(wp.vec3(1.0, 0.93, 1.07)), -1)
            if cnt % 2 == 1:
                s = -1.0
        out[tid] = wp.where(s < 0.0, -d, d)

    @wp.kernel
    def ray_kernel(
        mesh: wp.uint64,
        starts: wp.array(dtype=wp.vec3),
        dirs: wp.array(dtype=wp.vec3),
        max_t: float,
        out: wp.array(dtype=float),
    ):
        tid = wp.tid()
        d = wp.normalize(dirs[tid])
        q = wp.mesh_query_ray(mesh, starts[tid], d, max_t, -1)
        t = -1.0
        if q.result:
            t = q.t
        out[tid] = t

    _wp = wp
    _kernels = {"udf": udf_kernel, "sdf": sdf_kernel, "ray": ray_kernel}
    return _wp, _kernels


def _wp_mesh(mesh: trimesh.Trimesh):
    wp, _ = _warp()
    pts = wp.array(np.asarray(mesh.vertices, dtype=np.float32), dtype=wp.vec3, device="cpu")
    idx = wp.array(np.asarray(mesh.faces, dtype=np.int32).ravel(), dtype=wp.int32, device="cpu")
    return wp.Mesh(points=pts, indices=idx)


def _run_point_kernel(name: str, mesh: trimesh.Trimesh, points: np.ndarray, max_dist: float) -> np.ndarray:
    wp, k = _warp()
    points = np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 3))
    out = np.empty(len(points), dtype=np.float32)
    if len(points) == 0 or len(mesh.faces) == 0:
        out[:] = max_dist
        return out.astype(np.float64)
    wm = _wp_mesh(mesh)
    chunk = 4_000_000
    for s in range(0, len(points), chunk):
        p = wp.array(points[s : s + chunk], dtype=wp.vec3, device="cpu")
        o = wp.empty(len(p), dtype=float, device="cpu")
        wp.launch(k[name], dim=len(p), inputs=[wm.id, p, float(max_dist), o], device="cpu")
        out[s : s + chunk] = o.numpy()
    return out.astype(np.float64)


def unsigned_distance(mesh: trimesh.Trimesh, points: np.ndarray, max_dist: float = 1.0) -> np.ndarray:
    """Distance (m) from each point ``[N, 3]`` to the nearest triangle of ``mesh``, clamped at ``max_dist``."""
    return _run_point_kernel("udf", mesh, points, max_dist)


def signed_distance(mesh: trimesh.Trimesh, points: np.ndarray, max_dist: float = 1.0) -> np.ndarray:
    """Signed distance (m), negative inside the closed ``mesh``; magnitude clamped at ``max_dist``.

    Inside/outside is decided by ray-crossing parity, so it does not depend on the winding, but
    the mesh must be closed.
    """
    return _run_point_kernel("sdf", mesh, points, max_dist)


def ray_distance(mesh: trimesh.Trimesh, starts: np.ndarray, dirs: np.ndarray, max_t: float = 10.0) -> np.ndarray:
    """Distance (m) along each ray (``starts``, ``dirs`` ``[N, 3]``, any length) to its first hit; ``inf`` on a miss."""
    wp, k = _warp()
    starts = np.ascontiguousarray(np.asarray(starts, dtype=np.float32).reshape(-1, 3))
    dirs = np.ascontiguousarray(np.broadcast_to(np.asarray(dirs, dtype=np.float32), starts.shape))
    wm = _wp_mesh(mesh)
    s = wp.array(starts, dtype=wp.vec3, device="cpu")
    d = wp.array(dirs, dtype=wp.vec3, device="cpu")
    o = wp.empty(len(starts), dtype=float, device="cpu")
    wp.launch(k["ray"], dim=len(starts), inputs=[wm.id, s, d, float(max_t), o], device="cpu")
    t = o.numpy().astype(np.float64)
    t[t < 0.0] = np.inf
    return t


# ---------------------------------------------------------------------------------------------
# grids, level sets and decimation


def grid_points(lo: np.ndarray, hi: np.ndarray, pitch: float) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int]]:
    """Regular grid covering ``[lo, hi]`` (m): returns ``(origin, points [N, 3], shape)`` in C order."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    shape = tuple(int(np.ceil((b - a) / pitch)) + 1 for a, b in zip(lo, hi, strict=True))
    axes = [lo[i] + pitch * np.arange(shape[i]) for i in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return lo, pts, shape  # type: ignore[return-value]


def _manifold_simplify(mesh: trimesh.Trimesh, tolerance: float) -> trimesh.Trimesh:
    """manifold3d's simplification: a subset of the vertices, surfaces moved by less than ``tolerance``."""
    import manifold3d

    man = manifold3d.Manifold(
        manifold3d.Mesh64(
            vert_properties=np.asarray(mesh.vertices, dtype=np.float64),
            tri_verts=np.asarray(mesh.faces, dtype=np.uint64),
        )
    )
    if man.status() != manifold3d.Error.NoError or man.is_empty():
        raise MeshError(f"cannot simplify mesh: it is not a closed 2-manifold ({man.status()}); repair it first")
    m = man.simplify(tolerance).to_mesh64()
    return trimesh.Trimesh(np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts, dtype=np.int64), process=True)


def _qem_decimate(mesh: trimesh.Trimesh, target_vertices: int, max_error: float) -> trimesh.Trimesh:
    """Quadric-error edge-collapse decimation (Garland & Heckbert) of a closed 2-manifold.

    Collapses the cheapest edge (its cost is the summed squared distance of the new vertex to the
    original face planes around it) while the mesh has more than ``target_vertices`` vertices and the
    cost stays below ``max_error``^2 (m^2). A collapse is skipped when it would break the manifold
    (link condition), flip a face, turn a face more than 60 degrees from its input orientation or
    make a sliver. Returns the input when the result is not a volume.
    """
    import heapq

    V = np.array(mesh.vertices, dtype=np.float64)
    F = np.array(mesh.faces, dtype=np.int64)
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    ref_n = nrm.copy()  # each face keeps its identity; its normal may not drift far from this
    plane = np.concatenate([nrm, -np.einsum("ij,ij->i", nrm, V[F[:, 0]])[:, None]], 1)
    K = plane[:, :, None] * plane[:, None, :]
    Q = np.zeros((len(V), 4, 4))
    for k in range(3):
        np.add.at(Q, F[:, k], K)
    vf = [set() for _ in range(len(V))]
    for i, (a, b, c) in enumerate(F.tolist()):
        vf[a].add(i)
        vf[b].add(i)
        vf[c].add(i)
    face_alive = np.ones(len(F), dtype=bool)
    alive = np.ones(len(V), dtype=bool)
    version = np.zeros(len(V), dtype=np.int64)

    def best(us, vs):
        q = Q[us] + Q[vs]
        mid = 0.5 * (V[us] + V[vs])
        x = mid.copy()
        a, rhs = q[:, :3, :3], -q[:, :3, 3]
        det = np.linalg.det(a)
        good = np.abs(det) > 1e-10
        if good.any():
            x[good] = np.linalg.solve(a[good], rhs[good][:, :, None])[:, :, 0]
        elen = np.linalg.norm(V[us] - V[vs], axis=1)
        far = np.linalg.norm(x - mid, axis=1) > elen  # ill-conditioned: stay on the edge
        cands = np.stack([x, V[us], V[vs], mid], 1)
        h = np.concatenate([cands, np.ones(cands.shape[:2] + (1,))], 2)
        cost = np.einsum("kci,kij,kcj->kc", h, q, h)
        cost[far, 0] = np.inf
        j = np.argmin(cost, axis=1)
        r = np.arange(len(us))
        return np.maximum(cost[r, j], 0.0), cands[r, j]

    heap = []
    counter = 0

    def push(us, vs):
        nonlocal counter
        if len(us) == 0:
            return
        us, vs = np.asarray(us), np.asarray(vs)
        cost, x = best(us, vs)
        for c, u, v, xx in zip(cost.tolist(), us.tolist(), vs.tolist(), x, strict=True):
            counter += 1
            heapq.heappush(heap, (c, counter, u, v, int(version[u]), int(version[v]), xx))

    e = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)
    push(e[:, 0], e[:, 1])
    n_alive = len(V)
    max_err2 = max_error * max_error
    while n_alive > target_vertices and heap:
        c, _, u, v, vu, vv, x = heapq.heappop(heap)
        if c > max_err2:
            break
        if not (alive[u] and alive[v]) or version[u] != vu or version[v] != vv:
            continue
        shared = vf[u] & vf[v]
        if len(shared) != 2:
            continue
        nu = set(F[list(vf[u])].ravel().tolist()) - {u}
        nv = set(F[list(vf[v])].ravel().tolist()) - {v}
        opp = set(F[list(shared)].ravel().tolist()) - {u, v}
        if (nu & nv) != opp or len(nu | nv) <= 4:
            continue
        changed = np.array(sorted((vf[u] | vf[v]) - shared))
        tri = V[F[changed]]
        old_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        moved = (F[changed] == u) | (F[changed] == v)
        tri[moved] = x
        new_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        on, nn = np.linalg.norm(old_n, axis=1), np.linalg.norm(new_n, axis=1)
        el = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
        if (
            np.any(np.einsum("ij,ij->i", old_n, new_n) <= 0.5 * on * nn)  # no flip in this step
            or np.any(np.einsum("ij,ij->i", ref_n[changed], new_n) <= 0.5 * nn)  # nor drift from the input
            or np.any(nn < 0.1 * el * el)  # no slivers
        ):
            continue
        # collapse v into u, placed at x
        for f in shared:
            face_alive[f] = False
            for w in F[f].tolist():
                vf[w].discard(f)
        for f in vf[v]:
            F[f][F[f] == v] = u
        vf[u] |= vf[v]
        vf[v] = set()
        alive[v] = False
        V[u] = x
        Q[u] += Q[v]
        version[u] += 1
        n_alive -= 1
        ring = sorted(set(F[list(vf[u])].ravel().tolist()) - {u})
        push([u] * len(ring), ring)
    out = trimesh.Trimesh(V, F[face_alive], process=False)
    out.remove_unreferenced_vertices()
    out.merge_vertices()
    if not out.is_volume or len(out.split(only_watertight=False)) != len(mesh.split(only_watertight=False)):
        return mesh
    return out


def simplify_solid(mesh: trimesh.Trimesh, target_vertices: int | None, max_tolerance: float) -> trimesh.Trimesh:
    """Decimate a closed manifold mesh to about ``target_vertices`` vertices, keeping it a volume.

    First manifold3d's simplification removes redundant vertices (surfaces move < a quarter of
    ``max_tolerance``, m); then quadric-error edge collapses continue down to ``target_vertices``.
    The result is accepted only if none of its vertices, edge midpoints and face centres is farther
    than ``max_tolerance`` from the input surface and no input vertex is farther from it; otherwise
    the target is raised. ``target_vertices=None`` does only the first step.
    """
    m = _manifold_simplify(mesh, 0.25 * max_tolerance)
    target = target_vertices
    while target is not None and len(m.vertices) > target:
        d = _qem_decimate(m, target, 4.0 * max_tolerance)
        tri = d.triangles
        probes = np.concatenate([d.vertices, tri.mean(axis=1), 0.5 * (tri + np.roll(tri, 1, axis=1)).reshape(-1, 3)])
        err = max(
            unsigned_distance(mesh, probes, 4 * max_tolerance).max(),
            unsigned_distance(d, mesh.vertices, 4 * max_tolerance).max(),
        )
        if err <= max_tolerance:
            return d
        target = int(target * 1.3)
    return m


def levelset_to_mesh(
    field: np.ndarray,
    origin: np.ndarray,
    pitch: float,
    target_vertices: int | None = None,
    max_tolerance: float | None = None,
) -> trimesh.Trimesh:
    """Closed surface of the solid ``{field < 0}`` sampled on a grid.

    ``field[i, j, k]`` is the value at ``origin + pitch * (i, j, k)`` (m).

    Extracted with ``skimage.measure.marching_cubes`` (the grid is padded with "outside" so the
    surface closes), cleaned, then decimated (see :func:`simplify_solid`). Returns an outward-wound
    watertight mesh in the grid's frame (m).
    """
    from skimage import measure

    f = np.pad(np.asarray(field, dtype=np.float64), 1, constant_values=max(float(np.max(field)), pitch))
    if not (f < 0).any():
        raise MeshError("the solid is empty: nothing of the surface is thicker than zero; pass a larger thickness")
    # keep the iso-surface off the grid nodes, or vertices of neighbouring cells coincide
    eps = 1e-3 * pitch
    f = np.where(np.abs(f) < eps, np.where(f < 0, -eps, eps), f)
    verts, faces, _, _ = measure.marching_cubes(f, level=0.0, spacing=(pitch, pitch, pitch))
    # skimage shares vertices between cells: the surface is closed as it is (no merging)
    m = trimesh.Trimesh(verts + np.asarray(origin) - pitch, faces, process=False)
    if not m.is_watertight:
        raise MeshError("level-set surface is not closed (internal error); try another grid pitch")
    if m.volume < 0:
        m.invert()
    if max_tolerance is None:
        max_tolerance = 0.25 * pitch
    return simplify_solid(m, target_vertices, max_tolerance)


def thicken(
    surface: trimesh.Trimesh,
    thickness: float,
    pitch: float | None = None,
    target_vertices: int | None = 3000,
) -> trimesh.Trimesh:
    """Solid slab around an open (thin-shell) surface: ``{x : distance(x, surface) < thickness / 2}``.

    ``thickness`` and ``pitch`` (grid spacing; default ``thickness / 4``, coarser for big meshes)
    are in metres, in the surface's frame. The unsigned distance is computed with Warp on a grid,
    the iso-surface is extracted with marching cubes and decimated to about ``target_vertices``
    while staying watertight. Open edges get rounded ends; a closed input surface gives a hollow
    solid with an inner void.
    """
    if not np.isfinite(thickness) or thickness <= 0.0:
        raise MeshError(f"thin-shell thickness must be a positive length in metres, got {thickness!r}")
    surface = trimesh.Trimesh(np.asarray(surface.vertices), np.asarray(surface.faces), process=True)
    surface.update_faces(surface.nondegenerate_faces(height=1e-12))
    if len(surface.faces) == 0:
        raise MeshError("cannot thicken a surface with no non-degenerate faces; check the mesh file")
    half = 0.5 * thickness
    size = surface.bounds[1] - surface.bounds[0] + thickness
    if pitch is None:
        # thickness / 4, coarsened (down to thickness / 2.5) to keep the grid within bounds
        pitch = max(thickness / 4.0, float(np.cbrt(np.prod(size + 1e-9) / _MAX_GRID_POINTS)) * 1.05)
        if pitch > thickness / 2.5:
            raise MeshError(
                f"thin-shell thickness {thickness:g} m is too small for a mesh {float(size.max()):.3g} m across; "
                "pass a larger thickness or check the mesh units (scale)"
            )
    lo = surface.bounds[0] - half - 2 * pitch
    hi = surface.bounds[1] + half + 2 * pitch
    if np.prod(np.ceil((hi - lo) / pitch) + 1) > 2 * _MAX_GRID_POINTS:
        raise MeshError(f"thicken grid too large for pitch {pitch:g} m; pass a larger pitch")
    origin, pts, shape = grid_points(lo, hi, pitch)
    d = unsigned_distance(surface, pts, max_dist=half + 3 * pitch).reshape(shape)
    return levelset_to_mesh(d - half, origin, pitch, target_vertices=target_vertices, max_tolerance=0.08 * thickness)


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
