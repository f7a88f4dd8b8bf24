"""Thin-shell thickening, level-set surfaces and volume-preserving mesh simplification.

:func:`thicken` turns an open surface (a single-sheet cup, a scanned shell) into a solid slab: the
unsigned distance to the surface is sampled on a regular grid (:func:`grid_points`), the solid
``{distance < thickness / 2}`` is extracted with marching cubes (:func:`levelset_to_mesh`) and
decimated while staying a closed volume (:func:`simplify_solid`). All lengths are in metres, in
the surface's own frame. The distances come from :func:`fluidmanip.geometry.query.unsigned_distances`
on Warp's CPU device (Warp is imported on first use, not when this module is imported).
"""

from __future__ import annotations

import numpy as np
import trimesh

from fluidmanip.errors import MeshError

# Largest grid (points) that thicken() builds before refusing.
_MAX_GRID_POINTS = 8_000_000


def _unsigned_distance(mesh: trimesh.Trimesh, points: np.ndarray, max_dist: float) -> np.ndarray:
    """Distance (m) from each point ``[N, 3]`` to the nearest triangle of ``mesh``, clamped at ``max_dist``."""
    from fluidmanip.geometry import query

    return query.unsigned_distances(query.BodyMesh.from_trimesh(mesh), points, max_dist)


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
            _unsigned_distance(mesh, probes, 4 * max_tolerance).max(),
            _unsigned_distance(d, mesh.vertices, 4 * max_tolerance).max(),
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
    d = _unsigned_distance(surface, pts, max_dist=half + 3 * pitch).reshape(shape)
    return levelset_to_mesh(d - half, origin, pitch, target_vertices=target_vertices, max_tolerance=0.08 * thickness)
