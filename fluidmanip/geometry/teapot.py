"""The Utah teapot as a watertight vessel with real walls, its lid welded on and its spout open.

Geometry source: Martin Newell's teapot (University of Utah, 1975), the published set of 32
bicubic Bezier patches over 306 control points (this variant includes the 4 bottom patches; the
numbers are the widely reproduced public data set, kept in ``assets/teapot.txt``). Units of the data: the body's
largest radius is 2.0, z is up, the spout points to +x and the bottom lies in z = 0.

Building the solid (metres, z up, spout +x, origin at the centre of the bottom, lowest point z=0):

* The patches are tessellated into thin surfaces: body (+ bottom), spout tube, handle tube, lid
  (+ the flat ring that welds it to the rim).
* The solid is a level set evaluated on a grid with Warp distance queries: each thin surface is
  thickened to ``wall`` (``distance < wall / 2``); the body wall is cut away inside the spout tube
  and the spout wall inside the body, so the body cavity opens into the spout; the handle and the
  lid are filled (no sealed pockets). Marching cubes then a manifold-preserving decimation give
  the mesh.
* For particle liquids the spout is widened where its cross-section is narrower than
  ``spout_min_half_width`` and the small inward-curled lip at its tip (2 patches) is left out:
  at 5 cm body radius Newell's spout bore is ~5 mm, too narrow for 6 mm particles.

Building takes a few seconds; results are cached under ``~/.cache/fluidmanip/meshes/`` (or
``$FLUIDMANIP_CACHE_DIR``) keyed by :data:`TEAPOT_VERSION` and the parameters.
"""

from __future__ import annotations

import hashlib
import os
from math import comb
from pathlib import Path

import numpy as np
import trimesh

from fluidmanip.atomic import atomic_file
from fluidmanip.errors import NoSpaceError
from fluidmanip.geometry.loading import grid_points, levelset_to_mesh, signed_distance, unsigned_distance

# Bump when the build changes (here or in loading.levelset_to_mesh): it keys the disk cache.
TEAPOT_VERSION = "teapot-1"

def _read_tables() -> tuple[np.ndarray, np.ndarray]:
    """``(patches [32, 4, 4] int64, control points [306, 3] float64)`` from ``assets/teapot.txt``."""
    text = (Path(__file__).resolve().parents[1] / "assets" / "teapot.txt").read_text()
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    cut = lines.index("[points]")
    patches = " ".join(lines[1:cut]).split()
    points = " ".join(lines[cut + 1:]).split()
    return np.array(patches, dtype=np.int64).reshape(32, 4, 4), np.array(points, dtype=np.float64).reshape(306, 3)


PATCHES, CONTROL_POINTS = _read_tables()

# patch groups (indices into PATCHES)
RIM, BODY, HANDLE, SPOUT, SPOUT_LIP, KNOB, LID, BOTTOM = (
    range(0, 4),
    range(4, 12),
    range(12, 16),
    range(16, 18),
    range(18, 20),
    range(20, 24),
    range(24, 28),
    range(28, 32),
)


def _bernstein(t: np.ndarray) -> np.ndarray:
    return np.stack([comb(3, i) * t**i * (1 - t) ** (3 - i) for i in range(4)], -1)


def eval_patch(k: int, n: int) -> np.ndarray:
    """Patch ``k`` evaluated on an ``(n+1) x (n+1)`` grid of its parameters: ``[n+1, n+1, 3]`` (data units)."""
    b = _bernstein(np.linspace(0.0, 1.0, n + 1))
    return np.einsum("ui,vj,ijc->uvc", b, b, CONTROL_POINTS[PATCHES[k]])


def _grid_faces(nu: int, nv: int, offset: int = 0) -> np.ndarray:
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    a = offset + i * nv + j
    b, c, d = a + nv, a + nv + 1, a + 1
    return np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])


def _surface(grids: list[np.ndarray]) -> trimesh.Trimesh:
    """Triangulate evaluated patch grids into one surface; shared edges merged, degenerate faces dropped."""
    verts, faces, off = [], [], 0
    for g in grids:
        nu, nv = g.shape[:2]
        verts.append(g.reshape(-1, 3))
        faces.append(_grid_faces(nu, nv, off))
        off += nu * nv
    m = trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)
    m.merge_vertices(digits_vertex=9)
    m.update_faces(m.nondegenerate_faces(height=1e-10))
    m.remove_unreferenced_vertices()
    return m


def _spout_grids(n: int, min_half: float) -> list[np.ndarray]:
    """Spout tube patches (two halves, rows along the spout), widened so every cross-section's
    half-extents are at least ``min_half`` (data units)."""
    g = [eval_patch(k, n) for k in SPOUT]
    out = [x.copy() for x in g]
    for u in range(n + 1):
        ring = np.concatenate([g[0][u], g[1][u]])
        top, bot = g[0][u, 0], g[0][u, -1]  # the two y = 0 points of the cross-section
        c = 0.5 * (top + bot)
        ep = (top - bot) / np.linalg.norm(top - bot)
        hp = 0.5 * np.linalg.norm(top - bot)
        hy = np.abs(ring[:, 1]).max()
        sp, sy = max(1.0, min_half / hp), max(1.0, min_half / hy)
        for x in out:
            d = x[u] - c
            a = d @ ep
            x[u] = c + d + (sp - 1) * a[:, None] * ep + (sy - 1) * d[:, 1:2] * np.array([0.0, 1.0, 0.0])
    return out


def _ring(grids: list[np.ndarray], row: int) -> np.ndarray:
    """Closed ring of points from one parameter row of several patches, duplicates removed."""
    pts = np.concatenate([gr[row] for gr in grids])
    _, first = np.unique(np.round(pts, 9), axis=0, return_index=True)
    return pts[np.sort(first)]


def _closed(surface_grids: list[np.ndarray], rings: list[np.ndarray]) -> trimesh.Trimesh:
    """Surface closed by fans over ``rings`` (for inside/outside tests only)."""
    caps = []
    for r in rings:
        c = r.mean(axis=0)
        caps.append(np.stack([np.concatenate([r, r[:1]]), np.repeat(c[None], len(r) + 1, 0)], 0))
    return _surface(surface_grids + caps)


def _smin(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Smooth minimum (polynomial, blend width ``k``): the union of two solids with a fillet."""
    w = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - 0.25 * k * w * w


def _signed_in_box(closed: trimesh.Trimesh, pts: np.ndarray, pad: float, max_dist: float) -> np.ndarray:
    """Signed distance to ``closed`` for points in its padded bounding box, ``+max_dist`` elsewhere."""
    out = np.full(len(pts), max_dist)
    lo, hi = closed.bounds[0] - pad, closed.bounds[1] + pad
    sel = np.all((pts >= lo) & (pts <= hi), axis=1)
    out[sel] = signed_distance(closed, pts[sel], max_dist)
    return out


def _build(body_radius, wall, spout_min_half_width, pitch, target_vertices) -> trimesh.Trimesh:
    s = body_radius / 2.0  # data units -> metres
    h = wall / 2 / s
    p = pitch / s
    # thin surfaces (data units)
    # (patches sharing an edge use the same resolution, so the closed versions are really closed)
    body_g = [eval_patch(k, 16) for k in (*RIM, *BODY, *BOTTOM)]
    spout_g = _spout_grids(20, spout_min_half_width / s)
    handle_g = [eval_patch(k, 14) for k in HANDLE]
    lid_g = [eval_patch(k, 16) for k in (*KNOB, *LID)]
    rim_ring = _ring(body_g[:4], 0)  # r = 1.4, z = 2.4
    lid_ring = _ring(lid_g[4:], -1)  # r = 1.3, z = 2.4
    # flat weld ring between the lid's edge and the rim's inner edge (same angular sampling)
    ann = np.stack([np.concatenate([lid_ring, lid_ring[:1]]), np.concatenate([rim_ring, rim_ring[:1]])], 0)
    S_body, S_spout, S_handle = _surface(body_g), _surface(spout_g), _surface(handle_g)
    S_lid = _surface(lid_g + [ann])
    C_body = _closed(body_g, [rim_ring])
    C_spout = _closed(spout_g, [_ring(spout_g, 0), _ring(spout_g, -1)])
    C_handle = _closed(handle_g, [_ring(handle_g[:2], 0), _ring(handle_g[2:], -1)])
    C_lid = _closed(lid_g, [lid_ring])
    allv = np.concatenate([S_body.vertices, S_spout.vertices, S_handle.vertices, S_lid.vertices])
    origin, pts, shape = grid_points(allv.min(0) - h - 3 * p, allv.max(0) + h + 3 * p, p)
    md = h + 3 * p
    big = 10.0 * md
    dB, dS = unsigned_distance(S_body, pts, md), unsigned_distance(S_spout, pts, md)
    dH, dL = unsigned_distance(S_handle, pts, md), unsigned_distance(S_lid, pts, md)
    sdS = _signed_in_box(C_spout, pts, md, big)
    sdB = np.full(len(pts), big)
    near = sdS < big
    sdB[near] = signed_distance(C_body, pts[near], big)
    sdH = _signed_in_box(C_handle, pts, md, big)
    sdL = _signed_in_box(C_lid, pts, md, big)
    f_body = np.maximum(dB - h, -(sdS + h))  # body wall, cut open inside the spout tube
    f_spout = np.maximum(dS - h, -(sdB + h))  # spout wall, removed inside the body cavity
    f_handle = np.minimum(dH - h, sdH)  # filled handle
    f_lid = np.minimum(dL - h, sdL)  # filled lid, welded to the rim
    # smooth unions: junctions get fillets of about h instead of crevices
    f = _smin(_smin(_smin(f_body, f_spout, h), f_handle, h), f_lid, h).reshape(shape)
    mesh = levelset_to_mesh(f * s, origin * s, pitch, target_vertices=target_vertices, max_tolerance=0.08 * wall)
    mesh.apply_translation([0.0, 0.0, -mesh.bounds[0, 2]])
    return mesh


def _cache_dir() -> Path:
    return Path(os.environ.get("FLUIDMANIP_CACHE_DIR", Path.home() / ".cache" / "fluidmanip")) / "meshes"


def teapot(
    body_radius: float = 0.05,
    wall: float = 0.0045,
    spout_min_half_width: float = 0.01,
    pitch: float = 0.001,
    target_vertices: int = 3000,
    cache: bool = True,
) -> trimesh.Trimesh:
    """Utah teapot jug: closed vessel with ``wall``-thick walls, lid welded on, spout open.

    Metres, body frame: z up, spout toward +x, handle toward -x, origin at the centre of the
    bottom with the lowest point at z = 0. ``body_radius`` scales Newell's data (its largest body
    radius, 2.0 units, maps to it); ``spout_min_half_width`` widens the spout's thin sections to at
    least this half-width (of the thin surface: the default leaves a bore of about 15 mm at the
    tip, room for 6 mm particles kept 3 mm from the walls); ``pitch`` is the grid spacing of the
    level set. The result (about ``target_vertices`` vertices) is cached on disk when ``cache`` is
    set; building takes several seconds.
    """
    key = f"{TEAPOT_VERSION}:{body_radius!r}:{wall!r}:{spout_min_half_width!r}:{pitch!r}:{target_vertices!r}"
    path = _cache_dir() / f"teapot-{hashlib.sha1(key.encode()).hexdigest()[:16]}.npz"
    if cache and path.exists():
        try:
            with np.load(path) as z:
                m = trimesh.Trimesh(z["vertices"], z["faces"], process=False)
            if m.is_volume:
                return m
        except Exception:
            pass  # a corrupt cache entry is rebuilt
    m = _build(body_radius, wall, spout_min_half_width, pitch, target_vertices)
    if cache:
        try:
            with atomic_file(path, ".npz") as tmp:  # the suffix stops np.savez from appending one
                np.savez(tmp, vertices=np.asarray(m.vertices), faces=np.asarray(m.faces))
        except (OSError, NoSpaceError):
            pass  # an unwritable cache only costs rebuild time
    return m
