"""The Utah teapot as a watertight vessel with real walls, its lid welded on and its spout open.

Geometry source: Martin Newell's teapot (University of Utah, 1975), the published set of 32
bicubic Bezier patches over 306 control points (this variant includes the 4 bottom patches; the
numbers are the widely reproduced public data set, re-typed here). Units of the data: the body's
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

from fluidmanip.geometry.loading import grid_points, levelset_to_mesh, signed_distance, unsigned_distance

# Bump when the build changes (here or in loading.levelset_to_mesh): it keys the disk cache.
TEAPOT_VERSION = "teapot-1"

# 32 patches x 16 control-point indices (0-based), rows of 4 along the first parameter.
_PATCHES = """
0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15
3 16 17 18 7 19 20 21 11 22 23 24 15 25 26 27
18 28 29 30 21 31 32 33 24 34 35 36 27 37 38 39
30 40 41 0 33 42 43 4 36 44 45 8 39 46 47 12
12 13 14 15 48 49 50 51 52 53 54 55 56 57 58 59
15 25 26 27 51 60 61 62 55 63 64 65 59 66 67 68
27 37 38 39 62 69 70 71 65 72 73 74 68 75 76 77
39 46 47 12 71 78 79 48 74 80 81 52 77 82 83 56
56 57 58 59 84 85 86 87 88 89 90 91 92 93 94 95
59 66 67 68 87 96 97 98 91 99 100 101 95 102 103 104
68 75 76 77 98 105 106 107 101 108 109 110 104 111 112 113
77 82 83 56 107 114 115 84 110 116 117 88 113 118 119 92
120 121 122 123 124 125 126 127 128 129 130 131 132 133 134 135
123 136 137 120 127 138 139 124 131 140 141 128 135 142 143 132
132 133 134 135 144 145 146 147 148 149 150 151 68 152 153 154
135 142 143 132 147 155 156 144 151 157 158 148 154 159 160 68
161 162 163 164 165 166 167 168 169 170 171 172 173 174 175 176
164 177 178 161 168 179 180 165 172 181 182 169 176 183 184 173
173 174 175 176 185 186 187 188 189 190 191 192 193 194 195 196
176 183 184 173 188 197 198 185 192 199 200 189 196 201 202 193
203 203 203 203 206 207 208 209 210 210 210 210 211 212 213 214
203 203 203 203 209 216 217 218 210 210 210 210 214 219 220 221
203 203 203 203 218 223 224 225 210 210 210 210 221 226 227 228
203 203 203 203 225 229 230 206 210 210 210 210 228 231 232 211
211 212 213 214 233 234 235 236 237 238 239 240 241 242 243 244
214 219 220 221 236 245 246 247 240 248 249 250 244 251 252 253
221 226 227 228 247 254 255 256 250 257 258 259 253 260 261 262
228 231 232 211 256 263 264 233 259 265 266 237 262 267 268 241
269 269 269 269 278 279 280 281 274 275 276 277 270 271 272 273
269 269 269 269 281 288 289 290 277 285 286 287 273 282 283 284
269 269 269 269 290 297 298 299 287 294 295 296 284 291 292 293
269 269 269 269 299 304 305 278 296 302 303 274 293 300 301 270
"""

# 306 control points (x y z), data units.
_POINTS = """
1.4 0 2.4  1.4 -0.784 2.4  0.784 -1.4 2.4  0 -1.4 2.4
1.3375 0 2.53125  1.3375 -0.749 2.53125  0.749 -1.3375 2.53125  0 -1.3375 2.53125
1.4375 0 2.53125  1.4375 -0.805 2.53125  0.805 -1.4375 2.53125  0 -1.4375 2.53125
1.5 0 2.4  1.5 -0.84 2.4  0.84 -1.5 2.4  0 -1.5 2.4
-0.784 -1.4 2.4  -1.4 -0.784 2.4  -1.4 0 2.4
-0.749 -1.3375 2.53125  -1.3375 -0.749 2.53125  -1.3375 0 2.53125
-0.805 -1.4375 2.53125  -1.4375 -0.805 2.53125  -1.4375 0 2.53125
-0.84 -1.5 2.4  -1.5 -0.84 2.4  -1.5 0 2.4
-1.4 0.784 2.4  -0.784 1.4 2.4  0 1.4 2.4
-1.3375 0.749 2.53125  -0.749 1.3375 2.53125  0 1.3375 2.53125
-1.4375 0.805 2.53125  -0.805 1.4375 2.53125  0 1.4375 2.53125
-1.5 0.84 2.4  -0.84 1.5 2.4  0 1.5 2.4
0.784 1.4 2.4  1.4 0.784 2.4
0.749 1.3375 2.53125  1.3375 0.749 2.53125
0.805 1.4375 2.53125  1.4375 0.805 2.53125
0.84 1.5 2.4  1.5 0.84 2.4
1.75 0 1.875  1.75 -0.98 1.875  0.98 -1.75 1.875  0 -1.75 1.875
2 0 1.35  2 -1.12 1.35  1.12 -2 1.35  0 -2 1.35
2 0 0.9  2 -1.12 0.9  1.12 -2 0.9  0 -2 0.9
-0.98 -1.75 1.875  -1.75 -0.98 1.875  -1.75 0 1.875
-1.12 -2 1.35  -2 -1.12 1.35  -2 0 1.35
-1.12 -2 0.9  -2 -1.12 0.9  -2 0 0.9
-1.75 0.98 1.875  -0.98 1.75 1.875  0 1.75 1.875
-2 1.12 1.35  -1.12 2 1.35  0 2 1.35
-2 1.12 0.9  -1.12 2 0.9  0 2 0.9
0.98 1.75 1.875  1.75 0.98 1.875
1.12 2 1.35  2 1.12 1.35
1.12 2 0.9  2 1.12 0.9
2 0 0.45  2 -1.12 0.45  1.12 -2 0.45  0 -2 0.45
1.5 0 0.225  1.5 -0.84 0.225  0.84 -1.5 0.225  0 -1.5 0.225
1.5 0 0.15  1.5 -0.84 0.15  0.84 -1.5 0.15  0 -1.5 0.15
-1.12 -2 0.45  -2 -1.12 0.45  -2 0 0.45
-0.84 -1.5 0.225  -1.5 -0.84 0.225  -1.5 0 0.225
-0.84 -1.5 0.15  -1.5 -0.84 0.15  -1.5 0 0.15
-2 1.12 0.45  -1.12 2 0.45  0 2 0.45
-1.5 0.84 0.225  -0.84 1.5 0.225  0 1.5 0.225
-1.5 0.84 0.15  -0.84 1.5 0.15  0 1.5 0.15
1.12 2 0.45  2 1.12 0.45
0.84 1.5 0.225  1.5 0.84 0.225
0.84 1.5 0.15  1.5 0.84 0.15
-1.6 0 2.025  -1.6 -0.3 2.025  -1.5 -0.3 2.25  -1.5 0 2.25
-2.3 0 2.025  -2.3 -0.3 2.025  -2.5 -0.3 2.25  -2.5 0 2.25
-2.7 0 2.025  -2.7 -0.3 2.025  -3 -0.3 2.25  -3 0 2.25
-2.7 0 1.8  -2.7 -0.3 1.8  -3 -0.3 1.8  -3 0 1.8
-1.5 0.3 2.25  -1.6 0.3 2.025  -2.5 0.3 2.25  -2.3 0.3 2.025
-3 0.3 2.25  -2.7 0.3 2.025  -3 0.3 1.8  -2.7 0.3 1.8
-2.7 0 1.575  -2.7 -0.3 1.575  -3 -0.3 1.35  -3 0 1.35
-2.5 0 1.125  -2.5 -0.3 1.125  -2.65 -0.3 0.9375  -2.65 0 0.9375
-2 -0.3 0.9  -1.9 -0.3 0.6  -1.9 0 0.6
-3 0.3 1.35  -2.7 0.3 1.575  -2.65 0.3 0.9375  -2.5 0.3 1.125
-1.9 0.3 0.6  -2 0.3 0.9
1.7 0 1.425  1.7 -0.66 1.425  1.7 -0.66 0.6  1.7 0 0.6
2.6 0 1.425  2.6 -0.66 1.425  3.1 -0.66 0.825  3.1 0 0.825
2.3 0 2.1  2.3 -0.25 2.1  2.4 -0.25 2.025  2.4 0 2.025
2.7 0 2.4  2.7 -0.25 2.4  3.3 -0.25 2.4  3.3 0 2.4
1.7 0.66 0.6  1.7 0.66 1.425  3.1 0.66 0.825  2.6 0.66 1.425
2.4 0.25 2.025  2.3 0.25 2.1  3.3 0.25 2.4  2.7 0.25 2.4
2.8 0 2.475  2.8 -0.25 2.475  3.525 -0.25 2.49375  3.525 0 2.49375
2.9 0 2.475  2.9 -0.15 2.475  3.45 -0.15 2.5125  3.45 0 2.5125
2.8 0 2.4  2.8 -0.15 2.4  3.2 -0.15 2.4  3.2 0 2.4
3.525 0.25 2.49375  2.8 0.25 2.475  3.45 0.15 2.5125  2.9 0.15 2.475
3.2 0.15 2.4  2.8 0.15 2.4
0 0 3.15  0 -0.002 3.15  0.002 0 3.15
0.8 0 3.15  0.8 -0.45 3.15  0.45 -0.8 3.15  0 -0.8 3.15
0 0 2.85
0.2 0 2.7  0.2 -0.112 2.7  0.112 -0.2 2.7  0 -0.2 2.7
-0.002 0 3.15  -0.45 -0.8 3.15  -0.8 -0.45 3.15  -0.8 0 3.15
-0.112 -0.2 2.7  -0.2 -0.112 2.7  -0.2 0 2.7
0 0.002 3.15  -0.8 0.45 3.15  -0.45 0.8 3.15  0 0.8 3.15
-0.2 0.112 2.7  -0.112 0.2 2.7  0 0.2 2.7
0.45 0.8 3.15  0.8 0.45 3.15
0.112 0.2 2.7  0.2 0.112 2.7
0.4 0 2.55  0.4 -0.224 2.55  0.224 -0.4 2.55  0 -0.4 2.55
1.3 0 2.55  1.3 -0.728 2.55  0.728 -1.3 2.55  0 -1.3 2.55
1.3 0 2.4  1.3 -0.728 2.4  0.728 -1.3 2.4  0 -1.3 2.4
-0.224 -0.4 2.55  -0.4 -0.224 2.55  -0.4 0 2.55
-0.728 -1.3 2.55  -1.3 -0.728 2.55  -1.3 0 2.55
-0.728 -1.3 2.4  -1.3 -0.728 2.4  -1.3 0 2.4
-0.4 0.224 2.55  -0.224 0.4 2.55  0 0.4 2.55
-1.3 0.728 2.55  -0.728 1.3 2.55  0 1.3 2.55
-1.3 0.728 2.4  -0.728 1.3 2.4  0 1.3 2.4
0.224 0.4 2.55  0.4 0.224 2.55
0.728 1.3 2.55  1.3 0.728 2.55
0.728 1.3 2.4  1.3 0.728 2.4
0 0 0
1.5 0 0.15  1.5 0.84 0.15  0.84 1.5 0.15  0 1.5 0.15
1.5 0 0.075  1.5 0.84 0.075  0.84 1.5 0.075  0 1.5 0.075
1.425 0 0  1.425 0.798 0  0.798 1.425 0  0 1.425 0
-0.84 1.5 0.15  -1.5 0.84 0.15  -1.5 0 0.15
-0.84 1.5 0.075  -1.5 0.84 0.075  -1.5 0 0.075
-0.798 1.425 0  -1.425 0.798 0  -1.425 0 0
-1.5 -0.84 0.15  -0.84 -1.5 0.15  0 -1.5 0.15
-1.5 -0.84 0.075  -0.84 -1.5 0.075  0 -1.5 0.075
-1.425 -0.798 0  -0.798 -1.425 0  0 -1.425 0
0.84 -1.5 0.15  1.5 -0.84 0.15
0.84 -1.5 0.075  1.5 -0.84 0.075
0.798 -1.425 0  1.425 -0.798 0
"""

PATCHES = np.array(_PATCHES.split(), dtype=np.int64).reshape(32, 4, 4)
CONTROL_POINTS = np.array(_POINTS.split(), dtype=np.float64).reshape(306, 3)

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
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
            np.savez(tmp, vertices=np.asarray(m.vertices), faces=np.asarray(m.faces))
            os.replace(tmp, path)
        except OSError:
            pass  # an unwritable cache only costs rebuild time
    return m
