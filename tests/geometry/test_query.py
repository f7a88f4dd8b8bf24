import numpy as np
import trimesh

from fluidmanip.geometry import pose as pose_math
from fluidmanip.geometry.query import BodyMesh, closest_points


def test_closest_points_agree_with_trimesh(box_container, rng):
    pose = pose_math.make_pose([0.1, -0.2, 0.3], pose_math.quat_normalize(rng.normal(size=4)))
    body = BodyMesh.from_trimesh(box_container)
    pts_body = rng.uniform(-0.08, 0.12, size=(400, 3))
    pts = pose_math.apply(pose, pts_body)
    res = closest_points(body, pose, pts)
    ref_pt, ref_d, ref_face = trimesh.proximity.closest_point(box_container, pts_body)
    np.testing.assert_allclose(np.abs(res.signed_distance), ref_d, atol=2e-6)
    np.testing.assert_allclose(pose_math.apply_inverse(pose, res.point), ref_pt, atol=2e-6)
    inside = box_container.contains(pts_body)
    assert np.array_equal(res.signed_distance < 0, inside)
    # Barycentric reconstruction from the face and weights reproduces the closest point.
    tri = pose_math.apply(pose, box_container.vertices[box_container.faces[res.face]])
    np.testing.assert_allclose(np.einsum("nk,nkd->nd", res.bary, tri), res.point, atol=2e-6)
    # The normal points from the surface to the query outside, away from it inside.
    delta = pts - res.point
    cosine = np.sum(delta * res.normal, -1) / np.linalg.norm(delta, axis=-1)
    np.testing.assert_allclose(cosine, np.sign(res.signed_distance), atol=1e-4)


def test_max_distance_reports_nothing_found(box_container):
    body = BodyMesh.from_trimesh(box_container)
    res = closest_points(body, pose_math.IDENTITY, np.array([[0.0, 0.0, 1.0]]), max_dist=0.1)
    assert not res.found[0] and np.isinf(res.signed_distance[0])
