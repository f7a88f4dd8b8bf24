"""One drawn copy of an episode in the viser scene: particles, moving object meshes, floors, label.

The viewer draws the ground truth as one :class:`Side` and, for a rollout, the prediction as a
second one, either beside it (its group node shifted by :func:`fluidmanip.viewer.layout.side_offset`)
or in the same place. A side's nodes live under ``/<name>/``: ``particles`` (a point cloud),
``objects/<k>`` (object ``k``'s mesh, moved to its pose every frame), ``floor<k>`` (a grid for a
floor, which the ground truth treats as a half-space) and ``label``.

Only the current frame is ever sent to the browser: :meth:`Side.update` sends the particles'
positions (float16 relative to the side's node: viser's default precision, 0.25 mm at 0.4 m;
6 bytes per particle), their colours when they changed (uint8 RGB, 3 bytes per particle) and the
kinematic objects' poses. Each node update is one message that the browser handles on its main
thread, so a frame is kept to few of them: one cloud per side (viser's client rebuilds a cloud's
material when its colours change, which costs about as much as a second message, fewer than
splitting the particles into one constant-colour cloud per colour would), and two per moving object.
"""

from __future__ import annotations

import numpy as np

from fluidmanip.geometry.pose import apply, apply_inverse
from fluidmanip.viewer.layout import Extent, wxyz

MESH_RGB = (150, 155, 170)
MESH_OPACITY = 0.35


class Side:
    def __init__(self, server, name: str, label: str, ep, extent: Extent, point_size: float,
                 first: np.ndarray, colors: np.ndarray, offset: np.ndarray | None = None):
        """Add the nodes of ``ep`` at frame 0 (``first`` ``[N, 3]`` positions, ``colors`` ``[N, 3]`` or
        ``[3]`` uint8)."""
        self.server, self.name, self.ep = server, name, ep
        scene = server.scene
        self.group = scene.add_frame(f"/{name}", show_axes=False,
                                     position=np.zeros(3) if offset is None else np.asarray(offset, np.float64))
        self.points = scene.add_point_cloud(f"/{name}/particles", np.asarray(first, np.float32),
                                            np.asarray(colors, np.uint8), point_size=point_size,
                                            point_shape="circle", point_shading="flat")
        self.meshes, self.floors = {}, []
        for k, o in enumerate(ep.objects):
            pose = ep.poses[0, k]
            if o.plane:
                self.floors.append(self._add_floor(k, pose, extent))
                continue
            v, f = ep.mesh_of(k)
            self.meshes[k] = scene.add_mesh_simple(
                f"/{name}/objects/{k}", np.asarray(v, np.float32), np.asarray(f, np.uint32), color=MESH_RGB,
                opacity=MESH_OPACITY, side="double", cast_shadow=False, receive_shadow=False,
                position=pose[:3], wxyz=wxyz(pose))
        self.kinematic = [k for k in self.meshes if ep.objects[k].kinematic]
        top = extent.center + np.array([0.0, 0.0, 0.5 * extent.size[2] + 0.03])
        self.label = scene.add_label(f"/{name}/label", label, position=top, anchor="bottom-center")

    def _add_floor(self, k: int, pose: np.ndarray, extent: Extent):
        # The floor's top face (z_b = 0) under the scene, as a grid a little larger than its footprint
        # (and narrower than the side-by-side offset, so the two sides' floors do not overlap).
        c = apply_inverse(pose, extent.center)
        at = apply(pose, np.array([c[0], c[1], 0.0]))
        w, h = (1.1 * max(float(x), 0.05) for x in extent.size[:2])
        return self.server.scene.add_grid(f"/{self.name}/floor{k}", width=w, height=h, plane="xy",
                                          cell_size=0.02, section_size=0.1, position=at, wxyz=wxyz(pose),
                                          shadow_opacity=0.0)

    def update(self, t: int, positions: np.ndarray, colors: np.ndarray | None = None) -> None:
        """Show frame ``t``: particle ``positions`` ``[N, 3]`` (m); ``colors`` ``[N, 3]`` or ``[3]`` uint8,
        or None to keep the current ones."""
        self.points.points = np.asarray(positions, np.float32)
        if colors is not None:
            self.set_colors(colors)
        for k in self.kinematic:
            pose = self.ep.poses[t, k]
            self.meshes[k].position = pose[:3]
            self.meshes[k].wxyz = wxyz(pose)

    def set_colors(self, colors: np.ndarray) -> None:
        colors = np.asarray(colors, np.uint8)
        if colors.shape != self.points.colors.shape or not np.array_equal(colors, self.points.colors):
            self.points.colors = colors

    def set_point_size(self, size: float) -> None:
        self.points.point_size = float(size)

    def set_meshes_visible(self, visible: bool) -> None:
        for h in self.meshes.values():
            h.visible = visible

    def set_offset(self, offset: np.ndarray) -> None:
        self.group.position = np.asarray(offset, np.float64)

    def set_visible(self, visible: bool) -> None:
        self.group.visible = visible

    def remove(self) -> None:
        self.group.remove()  # removes the children with it
