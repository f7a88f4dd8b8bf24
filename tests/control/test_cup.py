import numpy as np
import pytest

from fluidmanip.control.cup import cavity_volume, fill_fraction, in_cup
from fluidmanip.evaluation.rotation import angular_velocity_curve
from fluidmanip.geometry import pose as pose_math
from fluidmanip.geometry.query import BodyMesh


def test_containment_count_matches_a_hand_made_case(box_container):
    """Open box: cavity 92 x 92 mm, 96 mm deep above a 4 mm floor."""
    body = BodyMesh.from_trimesh(box_container)
    assert abs(cavity_volume(body) - 0.092 * 0.092 * 0.096) / (0.092 * 0.092 * 0.096) < 0.05
    pose = pose_math.make_pose([0.3, -0.1, 0.05], pose_math.quat_from_axis_angle([0, 0, 1], 0.7))
    inside = np.array([[0, 0, 0.01], [0.04, 0.04, 0.09], [-0.03, 0.02, 0.05]])
    outside = np.array([[0, 0, 0.12], [0.06, 0, 0.05], [0, 0, -0.01], [0.0, 0.048, 0.05]])  # above, beside, below, in the wall
    pts = pose_math.apply(pose, np.concatenate([inside, outside]))
    assert in_cup(body, pose, pts).tolist() == [True] * 3 + [False] * 4
    f = fill_fraction(body, pose, pts, 0.006)
    np.testing.assert_allclose(f, 3 * 0.006**3 / cavity_volume(body))
    # The cavity moves with the cup: the same body-frame points count under any pose.
    tipped = pose_math.compose(pose, pose_math.make_pose([0, 0, 0], pose_math.quat_from_axis_angle([1, 0, 0], np.pi / 2)))
    assert in_cup(body, tipped, pose_math.apply(tipped, inside)).all()


def test_angular_velocity_of_a_rigid_spin():
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(200, 3))
    w = 0.1
    traj = np.stack([pose_math.apply(pose_math.make_pose([1, 2, 3], pose_math.quat_from_axis_angle([0, 1, 0], w * t)), x0) for t in range(10)])
    centers = np.tile([1.0, 2.0, 3.0], (10, 1))
    axes = np.tile([0.0, 1.0, 0.0], (10, 1))
    curve = angular_velocity_curve(traj, centers, axes)
    np.testing.assert_allclose(curve, 2 * np.tan(w / 2), rtol=1e-6)  # the chord rate of a finite rotation
    assert np.allclose(angular_velocity_curve(np.repeat(x0[None], 5, 0), centers[:5], axes[:5]), 0.0)


@pytest.mark.slow
def test_pour_scene_can_reach_the_highest_target():
    """The jug holds enough liquid to fill the cup past the 70 % target, and fits in the jug."""
    from fluidmanip.control.cup import cavity_volume
    from fluidmanip.control.pour import pour_scene
    from fluidmanip.geometry.query import BodyMesh
    from fluidmanip.scenes.scene_config import build_scene

    cfg, _ = pour_scene(0, 8)
    sc = build_scene(cfg, 0.006, 0.003)
    cup, jug = (sc.objects[sc.index(n)] for n in ("cup", "jug"))
    liquid = len(sc.particles) * 0.006**3
    assert liquid / cavity_volume(BodyMesh(cup.vertices, cup.faces)) > 0.8
    assert liquid / cavity_volume(BodyMesh(jug.vertices, jug.faces)) < 0.75
