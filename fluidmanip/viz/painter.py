"""The painter's algorithm of the renderer: mesh triangles sorted into depth slabs and filled as
compound outline paths, with the mesh work shared between panels.

Depth ordering. Matplotlib has no depth buffer, so the scene is drawn as a painter's algorithm in
``n_slabs`` depth slabs, far to near. Every slab draws, in order, the mesh triangles that face
away from the camera, the particles, then the triangles that face the camera and the meshes'
feature edges. A camera-facing triangle is sorted by its *nearest* vertex and a back-facing one
by its *farthest*, which is conservative for containment: a particle inside a closed translucent
container is always drawn after the container's far walls and before its near walls, so liquid
inside a jug looks inside it. (A particle outside and in front of a large camera-facing
triangle may get tinted by it; with translucent walls that is hard to notice.) To keep triangles
small enough for this sort, meshes are refined once (conforming midpoint splits of long edges,
within a face budget of ``max(4 F, F + 4096)``; see :mod:`fluidmanip.viz.meshprep`). The slab
boundaries are fixed depths relative to the camera centre (``±0.8 extent``), so they do not
flicker from frame to frame. The particles are split into the same slabs by
:mod:`fluidmanip.viz.panel`.

Speed. Triangles with the same slab, facing, object and quantised Lambert shade are filled as one
compound path holding only the group's outline: edges shared by two triangles of a group cancel
and the rest are chained into closed loops, all vectorised in numpy. Agg's cost grows with the
edge length it rasterises, so this is several times faster than drawing every triangle, and
shared edges leave no anti-aliasing seams. Panels that show the same objects at the same frame
and camera share the mesh work.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from matplotlib.path import Path

from fluidmanip.geometry.pose import quat_to_matrix
from fluidmanip.viz.camera import Camera
from fluidmanip.viz.meshprep import object_cache
from fluidmanip.viz.objects import RenderObject

_N_SHADES = 12  # quantisation levels of the Lambert shade (one compound path per level)
_AMBIENT = 0.38
_LIGHT_CAM = np.array([-0.35, 0.6, 0.72])  # light direction in camera coordinates (right, up, toward eye)

MOVETO, LINETO = Path.MOVETO, Path.LINETO


def _cycle_order(succ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For a permutation ``succ`` of edge ids: (the smallest id in each element's cycle, the number of
    steps from each element to the last element of its cycle before that smallest id)."""
    n = len(succ)
    steps = max(1, int(math.ceil(math.log2(n + 1))))
    rep = np.arange(n)
    s = succ
    for _ in range(steps):
        rep = np.minimum(rep, rep[s])
        s = s[s]
    last = succ == rep  # its successor starts the cycle again
    dist = np.where(last, 0, 1)
    nxt = np.where(last, np.arange(n), succ)
    for _ in range(steps):
        dist = dist + dist[nxt]
        nxt = nxt[nxt]
    return rep, dist


class _MeshFrame:
    """The mesh artists' content for one frame: per slab, back/front fill paths and colours and
    feature-edge paths and colours."""

    def __init__(self, n_slabs: int) -> None:
        self.fill_paths = [[[], []] for _ in range(n_slabs)]
        self.fill_colors = [[np.zeros((0, 4)), np.zeros((0, 4))] for _ in range(n_slabs)]
        self.edge_paths = [[] for _ in range(n_slabs)]
        self.edge_colors = [np.zeros((0, 4)) for _ in range(n_slabs)]


class PaintedScene:
    """Static, concatenated mesh data of a list of objects, with a one-frame memo so that panels
    showing the same objects (ground truth | learned) share the mesh work of each frame."""

    def __init__(self, objects: Sequence[RenderObject]) -> None:
        self.objects = list(objects)
        caches = [object_cache(o) for o in self.objects]
        self.floors = [(o, c) for o, c in zip(self.objects, caches) if o.is_floor]
        self.meshes = [(o, c) for o, c in zip(self.objects, caches) if not o.is_floor and len(c.faces)]
        self.edged = [(o, c) for o, c in zip(self.objects, caches) if not o.is_floor and len(c.edges)]
        cs = [c for _, c in self.meshes]
        self.v_off = np.cumsum([0] + [len(c.vertices) for c in cs])
        self.f_off = np.cumsum([0] + [len(c.faces) for c in cs])
        nv = int(self.v_off[-1])
        if cs:
            faces = np.concatenate([c.faces + o for c, o in zip(cs, self.v_off[:-1])])
            self.face_object = np.concatenate([np.full(len(c.faces), i) for i, c in enumerate(cs)])
            self.vertices = [c.vertices for c in cs]
            self.normals = [c.normals for c in cs]
        else:
            faces = np.zeros((0, 3), np.int64)
            self.face_object = np.zeros(0, np.int64)
        self.faces = faces
        # half-edges j*F + i: face i, corner j -> j+1, and the twin across a manifold edge
        nf = len(faces)
        self.he_face = np.tile(np.arange(nf), 3)
        self.he_a = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
        self.he_b = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
        lo, hi = np.minimum(self.he_a, self.he_b), np.maximum(self.he_a, self.he_b)
        order = np.argsort(lo * (nv + 1) + hi, kind="stable")
        key = (lo * (nv + 1) + hi)[order]
        twin = np.full(3 * nf, -1, dtype=np.int64)
        if len(key) >= 2:
            same_next = key[1:] == key[:-1]
            pair = same_next.copy()
            pair[1:] &= ~same_next[:-1]  # a run of exactly two equal keys
            if len(pair) >= 2:
                pair[:-1] &= ~same_next[1:]
            i = np.flatnonzero(pair)
            twin[order[i]] = order[i + 1]
            twin[order[i + 1]] = order[i]
        self.he_twin = twin
        has = twin >= 0
        self.he_opp = np.zeros(3 * nf, bool)
        self.he_opp[has] = self.he_a[has] == self.he_b[twin[has]]
        self.n_obj = len(cs)
        lv = _AMBIENT + (1.0 - _AMBIENT) * (np.arange(_N_SHADES) + 0.5) / _N_SHADES
        self.level_rgba = np.zeros((max(len(cs), 1), _N_SHADES, 2, 4))  # object, shade level, front
        for i, (o, c) in enumerate(self.meshes):
            self.level_rgba[i, :, :, :3] = np.clip(c.rgb[None] * lv[:, None] * 1.08, 0.0, 1.0)[:, None]
            self.level_rgba[i, :, 0, 3] = 0.8 * o.opacity
            self.level_rgba[i, :, 1, 3] = o.opacity
        self._memo_key = None
        self._memo: _MeshFrame | None = None

    def frame(self, frame_index: int, camera: Camera, n_slabs: int) -> _MeshFrame:
        key = (frame_index, camera, n_slabs)
        if key != self._memo_key:
            self._memo = self._compute(frame_index, camera, n_slabs)
            self._memo_key = key
        return self._memo

    @staticmethod
    def slab_cuts(camera: Camera, n_slabs: int) -> np.ndarray:
        """Depth cuts between slabs: fixed for a camera, so slabs do not flicker from frame to frame."""
        return np.linspace(-0.8 * camera.extent, 0.8 * camera.extent, n_slabs + 1)[1:-1]

    def _compute(self, frame_index: int, camera: Camera, n_slabs: int) -> _MeshFrame:
        out = _MeshFrame(n_slabs)
        basis = camera.basis
        center = np.asarray(camera.center)
        cuts = self.slab_cuts(camera, n_slabs)
        if self.meshes:
            pv = np.empty((int(self.v_off[-1]), 3))
            n_cam = np.empty((int(self.f_off[-1]), 3))
            for i, (o, _) in enumerate(self.meshes):
                pose = o.pose(frame_index)
                m = quat_to_matrix(pose[3:]).T @ basis.T  # body -> camera coordinates
                pv[self.v_off[i] : self.v_off[i + 1]] = self.vertices[i] @ m + (pose[:3] - center) @ basis.T
                n_cam[self.f_off[i] : self.f_off[i + 1]] = self.normals[i] @ m
            faces = self.faces
            depth = pv[:, 2][faces]
            front = n_cam[:, 2] > 0.0
            tri_key = np.where(front, depth.max(1), depth.min(1))
            light = _LIGHT_CAM / np.linalg.norm(_LIGHT_CAM)
            level = np.minimum((np.abs(n_cam @ light) * _N_SHADES).astype(np.int64), _N_SHADES - 1)
            slab = np.searchsorted(cuts, tri_key, side="right")
            group = ((slab * 2 + front) * self.n_obj + self.face_object) * _N_SHADES + level
            self._fill(out, pv[:, :2], group)
        for i, (o, c) in enumerate(self.edged):
            pose = o.pose(frame_index)
            m = quat_to_matrix(pose[3:]).T @ basis.T
            seg = (c.edge_vertices[c.edges.reshape(-1)] @ m + (pose[:3] - center) @ basis.T).reshape(-1, 2, 3)
            facing = (c.edge_normals[c.edge_faces.reshape(-1)] @ m[:, 2]).reshape(-1, 2)
            efront = np.any(facing > 0.0, axis=1)
            d = seg[:, :, 2]
            eslab = np.searchsorted(cuts, np.where(efront, d.max(1), d.min(1)), side="right")
            order = np.argsort(eslab, kind="stable")
            eslab = eslab[order]
            verts = seg[order][:, :, :2].reshape(-1, 2)
            bounds = np.concatenate([[0], np.flatnonzero(eslab[1:] != eslab[:-1]) + 1, [len(eslab)]])
            for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
                s = int(eslab[a])
                codes = np.tile(np.array([MOVETO, LINETO], dtype=Path.code_type), b - a)
                out.edge_paths[s].append(Path(verts[2 * a : 2 * b], codes, readonly=True))
                out.edge_colors[s] = np.concatenate([out.edge_colors[s], c.edge_rgba[None]])
        return out

    def _fill(self, out: _MeshFrame, xy: np.ndarray, group: np.ndarray) -> None:
        """One compound path per triangle group: the group's outline (see module docstring)."""
        f = self.faces
        p0, p1, p2 = xy[f[:, 0]], xy[f[:, 1]], xy[f[:, 2]]
        flip = (p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1]) - (p1[:, 1] - p0[:, 1]) * (p2[:, 0] - p0[:, 0]) < 0.0
        hf = self.he_face
        hg = group[hf]
        hflip = flip[hf]
        twin = self.he_twin
        has = twin >= 0
        tw = np.where(has, twin, 0)
        # a half-edge cancels against its twin when both are in one group and run opposite ways
        cancel = has & (hg == hg[tw]) & (self.he_opp == (hflip == hflip[tw]))
        keep = ~cancel
        ea = np.where(hflip, self.he_b, self.he_a)[keep]
        eb = np.where(hflip, self.he_a, self.he_b)[keep]
        eg = hg[keep]
        if len(eg) == 0:
            return
        nv = len(xy)
        # every vertex of a group has as many outgoing as incoming edges: pair them into loops
        succ = np.empty(len(eg), dtype=np.int64)
        succ[np.argsort(eg * nv + eb, kind="stable")] = np.argsort(eg * nv + ea, kind="stable")
        rep, dist = _cycle_order(succ)
        order = np.lexsort((-dist, rep, eg))
        verts = xy[ea[order]]
        codes = np.where(rep[order] == order, MOVETO, LINETO).astype(Path.code_type)
        eg = eg[order]
        cuts = np.flatnonzero(eg[1:] != eg[:-1]) + 1
        starts = np.concatenate([[0], cuts])
        ends = np.concatenate([cuts, [len(eg)]])
        gids = eg[starts]
        rest, lev = np.divmod(gids, _N_SHADES)
        rest, obj = np.divmod(rest, self.n_obj)
        slab, side = np.divmod(rest, 2)
        colors = self.level_rgba[obj, lev, side]
        for s in np.unique(slab).tolist():
            for fr in (0, 1):
                sel = np.flatnonzero((slab == s) & (side == fr))
                if len(sel):
                    out.fill_paths[s][fr] = [Path(verts[starts[i] : ends[i]], codes[starts[i] : ends[i]], readonly=True)
                                             for i in sel.tolist()]
                    out.fill_colors[s][fr] = colors[sel]


_SCENES: dict[tuple, PaintedScene] = {}


def painted_scene(objects: Sequence[RenderObject]) -> PaintedScene:
    """The cached :class:`PaintedScene` of ``objects`` (a few recent ones are kept; a scene holds its
    objects, so their ids cannot be reused while it is cached)."""
    key = tuple(id(o) for o in objects)
    scene = _SCENES.get(key)
    if scene is None:
        while len(_SCENES) >= 4:
            _SCENES.pop(next(iter(_SCENES)))
        scene = _SCENES[key] = PaintedScene(objects)
    return scene
