"""Tests of the matplotlib-Agg renderer (fluidmanip.viz.render)."""

from __future__ import annotations

import os

import imageio.v2 as imageio
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import fluidmanip.viz.camera as viz_camera
import fluidmanip.viz.meshprep as meshprep
import fluidmanip.viz.render as render
import fluidmanip.viz.writers as writers
from fluidmanip.errors import ConfigError, DataError, MeshError
from fluidmanip.geometry.pose import quat_from_axis_angle
from fluidmanip.viz import Camera, RenderObject, fit_camera, plot_curves, render_frame, render_snapshots, render_video

BLUE = np.array(render.DEFAULT_PARTICLE_COLOR)


def box_mesh(size):
    """Closed box ``[8, 3]`` / ``[12, 3]`` centred at the origin with outward counter-clockwise faces."""
    sx, sy, sz = np.asarray(size, dtype=float) / 2.0
    v = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])
    f = np.array([
        [0, 1, 3], [0, 3, 2],  # -x
        [4, 6, 7], [4, 7, 5],  # +x
        [0, 4, 5], [0, 5, 1],  # -y
        [2, 3, 7], [2, 7, 6],  # +y
        [0, 2, 6], [0, 6, 4],  # -z
        [1, 5, 7], [1, 7, 3],  # +z
    ])
    return v, f


@pytest.fixture(scope="module")
def scene():
    """A few hundred particles falling from rest, a box translating and rotating, and a floor."""
    rng = np.random.default_rng(0)
    T, N, dt = 12, 300, 1.0 / 60.0
    p0 = rng.uniform([-0.05, -0.05, 0.15], [0.05, 0.05, 0.25], size=(N, 3))
    t = np.arange(T) * dt
    traj = p0[None] + np.array([0.0, 0.0, -0.5 * 9.81])[None, None] * (t**2)[:, None, None]
    v, f = box_mesh([0.06, 0.04, 0.03])
    quat = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.linspace(0.0, 1.0, T))
    pos = np.stack([np.linspace(-0.1, 0.1, T), np.zeros(T), np.full(T, 0.05)], axis=1)
    box = RenderObject("box", v, f, np.concatenate([pos, quat], axis=1), color=(0.8, 0.5, 0.3))
    fv, ff = box_mesh([1.5, 1.5, 0.05])
    floor = RenderObject("floor", fv - [0, 0, 0.025], ff, np.array([0, 0, 0, 0, 0, 0, 1.0]), is_floor=True)
    return traj, [floor, box]


def bluish_pixels(img: np.ndarray) -> int:
    rgb = img[..., :3].astype(float) / 255.0
    return int(np.sum((rgb[..., 2] > 0.45) & (rgb[..., 2] - rgb[..., 0] > 0.25) & (rgb[..., 2] - rgb[..., 1] > 0.1)))


def test_render_snapshots_writes_grid_png(tmp_path, scene):
    traj, objects = scene
    path = tmp_path / "new" / "dir" / "snap.png"
    out = render_snapshots(path, [("ground truth", traj), ("learned", traj + 0.003)], objects, [0, 5, -1],
                           panel_size=(200, 160), dt=1 / 60)
    assert os.fspath(out) == os.fspath(path) and path.exists()
    img = imageio.imread(path)
    assert img.shape[:2] == (2 * 160, 3 * 200)
    assert img[..., :3].std() > 10  # not blank
    # particles visible in every cell
    for r in range(2):
        for c in range(3):
            assert bluish_pixels(img[r * 160 : (r + 1) * 160, c * 200 : (c + 1) * 200]) > 100
    assert [p.name for p in path.parent.iterdir()] == ["snap.png"]  # no temporary left behind


def test_render_video_frame_count_and_size(tmp_path, scene):
    traj, objects = scene
    path = tmp_path / "video.mp4"
    render_video(path, [("ground truth", traj), ("learned", traj)], objects, fps=10, stride=2,
                 panel_size=(161, 120), progress=False)
    reader = imageio.get_reader(path)
    frames = [im for im in reader]
    reader.close()
    assert len(frames) == 6  # frames 0, 2, ..., 10
    assert frames[0].shape == (120, 2 * 162, 3)  # panel width rounded up to even
    assert bluish_pixels(frames[0]) > 100
    assert [p.name for p in tmp_path.iterdir()] == ["video.mp4"]


def test_failed_video_leaves_no_file(tmp_path, scene, monkeypatch):
    traj, objects = scene
    real = writers.render_frame
    calls = []

    def flaky(*args, **kwargs):
        calls.append(1)
        if len(calls) == 5:
            raise RuntimeError("boom")
        return real(*args, **kwargs)

    monkeypatch.setattr(writers, "render_frame", flaky)
    path = tmp_path / "video.mp4"
    with pytest.raises(RuntimeError, match="boom"):
        render_video(path, [("gt", traj)], objects, panel_size=(64, 48), progress=False)
    assert list(tmp_path.iterdir()) == []
    # an existing file survives a failed rewrite untouched
    path.write_bytes(b"old")
    calls.clear()
    with pytest.raises(RuntimeError, match="boom"):
        render_video(path, [("gt", traj)], objects, panel_size=(64, 48), progress=False)
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["video.mp4"]


def test_fit_camera_ignores_floor_and_frames_everything(scene):
    traj, objects = scene
    cam = fit_camera(traj, objects, aspect=4 / 3)
    assert cam.is_fitted
    assert cam.extent < 0.5  # the 1.5 m floor does not dominate
    assert abs(fit_camera(traj, objects[1:], aspect=4 / 3).extent - cam.extent) < 1e-12
    half_w, half_h = viz_camera.visible_half_sizes(cam.extent, 4 / 3)
    box = objects[1]
    pts = np.concatenate([traj.reshape(-1, 3)] + [box.world_vertices(i) for i in range(len(traj))])
    scr = cam.project(pts)
    assert np.all(np.abs(scr[:, 0]) <= half_w) and np.all(np.abs(scr[:, 1]) <= half_h)
    # nothing to frame: a default view
    empty = fit_camera(np.zeros((3, 0, 3)), objects[:1])
    assert empty.extent == 1.0


def _pixel(fig, canvas, ax, point):
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[..., :3].astype(float) / 255.0
    x, y = ax.transData.transform(point)
    return img[img.shape[0] - 1 - int(round(y)), int(round(x))]


@pytest.mark.parametrize("in_front", [True, False])
def test_depth_order_of_particle_and_opaque_box(in_front):
    v, f = box_mesh([0.1, 0.1, 0.1])
    box = RenderObject("box", v, f, np.array([0, 0, 0, 0, 0, 0, 1.0]), color=(0.9, 0.2, 0.1), opacity=1.0)
    cam = Camera(azimuth_deg=-60, elevation_deg=20, center=(0, 0, 0), extent=0.3)
    toward_eye = cam.basis[2]
    particle = (0.2 if in_front else -0.2) * toward_eye
    fig = Figure(figsize=(2, 2), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    render_frame(ax, particle[None], [box], 0, cam, point_size=200.0)
    rgb = _pixel(fig, canvas, ax, (0.0, 0.0))
    if in_front:
        assert rgb[2] > rgb[0]  # the blue particle
    else:
        assert rgb[0] > rgb[2]  # hidden behind the red box


def test_particle_inside_translucent_container_is_tinted_but_visible():
    v, f = box_mesh([0.1, 0.1, 0.1])
    jar = RenderObject("jar", v, f, np.array([0, 0, 0, 0, 0, 0, 1.0]), color=(0.2, 0.8, 0.2), opacity=0.3)
    cam = Camera(center=(0, 0, 0), extent=0.3)
    fig = Figure(figsize=(2, 2), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    render_frame(ax, np.zeros((1, 3)), [jar], 0, cam, point_size=200.0)
    inside = _pixel(fig, canvas, ax, (0.0, 0.0))
    render_frame(ax, np.zeros((0, 3)), [jar], 0, cam)
    empty_jar = _pixel(fig, canvas, ax, (0.0, 0.0))
    render_frame(ax, np.zeros((1, 3)), [], 0, cam, point_size=200.0)
    bare = _pixel(fig, canvas, ax, (0.0, 0.0))
    assert inside[0] < empty_jar[0] - 0.3  # the particle shows through the near wall
    assert inside[1] > bare[1] + 0.03 and inside[2] < bare[2] - 0.1  # but is tinted green by it


def test_render_frame_reuses_artists_and_handles_empty_input(scene):
    traj, objects = scene
    fig = Figure(figsize=(3, 2), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    render_frame(ax, traj[0], objects, 0, title="a")
    n_children = len(ax.get_children())
    for i in range(1, 4):
        render_frame(ax, traj[i], objects, i, title=f"frame {i}")
    assert len(ax.get_children()) == n_children
    render_frame(ax, np.zeros((0, 3)), objects, 3)
    render_frame(ax, np.zeros((0, 3)), [], 0)
    render_frame(ax, traj[0], [], 0, camera=Camera(elevation_deg=90))
    canvas.draw()


def test_many_particles(tmp_path):
    rng = np.random.default_rng(1)
    pos = rng.normal(size=(1, 20_000, 3)) * 0.05
    path = tmp_path / "many.png"
    render_snapshots(path, [("cloud", pos)], [], [0], panel_size=(160, 120))
    assert bluish_pixels(imageio.imread(path)) > 500


def test_refinement_splits_long_edges_conformingly():
    v, f = box_mesh([1.0, 0.02, 0.02])  # a stick: long thin faces
    rv, rf = meshprep._refine_mesh(v, f, 0.2, 10_000)
    edges = np.sort(np.concatenate([rf[:, [0, 1]], rf[:, [1, 2]], rf[:, [2, 0]]]), axis=1)
    assert np.linalg.norm(rv[edges[:, 0]] - rv[edges[:, 1]], axis=1).max() <= 0.2 + 1e-12
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)  # still closed and conforming (no T-junctions)
    n0, a0 = meshprep._face_normals(v, f)
    n1, a1 = meshprep._face_normals(rv, rf)
    assert np.isclose(a0.sum(), a1.sum())  # same area, same orientation (outward normals)
    centroid = rv[rf].mean(1)
    assert np.all(np.sum(n1 * centroid, axis=1) > 0)


def test_validation_errors(scene, tmp_path):
    traj, objects = scene
    v, f = box_mesh([0.1, 0.1, 0.1])
    with pytest.raises(MeshError):
        RenderObject("bad", v, f + 100, np.zeros(7) + [0, 0, 0, 0, 0, 0, 1])
    with pytest.raises(DataError):
        RenderObject("bad", v, f, np.zeros((3, 6)))
    with pytest.raises(DataError):
        render_snapshots(tmp_path / "x.png", [("a", traj), ("b", traj[:-1])], objects, [0])
    with pytest.raises(DataError):
        render_snapshots(tmp_path / "x.png", [("a", np.concatenate([traj, traj]))], objects, [0])
    with pytest.raises(ConfigError):
        render_snapshots(tmp_path / "x.png", [("a", traj)], objects, [len(traj)])
    with pytest.raises(ConfigError):
        render_video(tmp_path / "x.mp4", [("a", traj)], objects, stride=0, progress=False)
    assert list(tmp_path.iterdir()) == []
    # the caller's arrays are copied, not frozen
    box = RenderObject("ok", v, f, np.array([0, 0, 0, 0, 0, 0, 2.0]))
    assert v.flags.writeable and np.isclose(box.poses[0, 6], 1.0)


def test_plot_curves(tmp_path):
    steps = np.arange(50)
    mean = 0.01 * np.sqrt(steps + 1)
    path = tmp_path / "plots" / "chamfer.png"
    plot_curves(path, {"learned": mean, "baseline": 2 * mean}, {"learned": (0.8 * mean, 1.2 * mean)},
                xlabel="rollout step", ylabel="Chamfer distance [m]", title="Chamfer vs step", logy=True)
    img = imageio.imread(path)
    assert img.ndim == 3 and img.shape[0] > 100 and img[..., :3].std() > 5
    with pytest.raises(DataError):
        plot_curves(tmp_path / "bad.png", {"a": mean}, None, x=steps[:-1])
