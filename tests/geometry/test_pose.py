import numpy as np

from fluidmanip.geometry import pose as pose_math


def random_poses(rng, n):
    q = pose_math.quat_normalize(rng.normal(size=(n, 4)))
    return np.concatenate([rng.normal(size=(n, 3)), q], -1)


def test_matrix_and_rotate_agree(rng):
    q = pose_math.quat_normalize(rng.normal(size=(50, 4)))
    v = rng.normal(size=(50, 3))
    m = pose_math.quat_to_matrix(q)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", m, v), pose_math.quat_rotate(q, v), atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", m, m), np.broadcast_to(np.eye(3), m.shape), atol=1e-12)
    np.testing.assert_allclose(pose_math.quat_from_matrix(m), q, atol=1e-10)


def test_compose_inverse_round_trip(rng):
    a, b = random_poses(rng, 20), random_poses(rng, 20)
    x = rng.normal(size=(20, 3))
    np.testing.assert_allclose(pose_math.apply(pose_math.compose(a, b), x), pose_math.apply(a, pose_math.apply(b, x)), atol=1e-12)
    np.testing.assert_allclose(pose_math.apply_inverse(a, pose_math.apply(a, x)), x, atol=1e-12)
    ident = pose_math.compose(pose_math.inverse(a), a)
    np.testing.assert_allclose(ident[:, :3], 0, atol=1e-12)
    np.testing.assert_allclose(np.abs(ident[:, 6]), 1, atol=1e-12)


def test_rotvec_round_trip_and_small_angles(rng):
    r = rng.normal(size=(30, 3))
    r = r / np.linalg.norm(r, axis=-1, keepdims=True) * rng.uniform(0, np.pi - 1e-3, (30, 1))
    np.testing.assert_allclose(pose_math.quat_to_rotvec(pose_math.quat_from_rotvec(r)), r, atol=1e-10)
    tiny = np.array([1e-10, -2e-10, 3e-10])
    np.testing.assert_allclose(pose_math.quat_to_rotvec(pose_math.quat_from_rotvec(tiny)), tiny, atol=1e-18)


def test_slerp_endpoints_and_midpoint():
    a = pose_math.make_pose([0, 0, 0], pose_math.quat_from_axis_angle([0, 0, 1], 0.0))
    b = pose_math.make_pose([1, 2, 3], pose_math.quat_from_axis_angle([0, 0, 1], 1.0))
    np.testing.assert_allclose(pose_math.interpolate(a, b, 0.0), a, atol=1e-12)
    np.testing.assert_allclose(pose_math.interpolate(a, b, 1.0), b, atol=1e-12)
    mid = pose_math.interpolate(a, b, 0.5)
    np.testing.assert_allclose(mid[:3], [0.5, 1, 1.5])
    np.testing.assert_allclose(mid[3:], pose_math.quat_from_axis_angle([0, 0, 1], 0.5), atol=1e-12)


def test_velocities_invert_integrate(rng):
    p = random_poses(rng, 10)
    v, w = rng.normal(size=(10, 3)), rng.normal(size=(10, 3))
    dt = 1 / 60
    v2, w2 = pose_math.velocities(p, pose_math.integrate(p, v, w, dt), dt)
    np.testing.assert_allclose(v2, v, atol=1e-9)
    np.testing.assert_allclose(w2, w, atol=1e-9)


def test_point_velocity_matches_finite_difference(rng):
    p = random_poses(rng, 1)[0]
    v, w = rng.normal(size=3), rng.normal(size=3)
    x_body = rng.normal(size=(5, 3))
    dt = 1e-6
    x0 = pose_math.apply(p, x_body)
    x1 = pose_math.apply(pose_math.integrate(p, v, w, dt), x_body)
    np.testing.assert_allclose((x1 - x0) / dt, pose_math.point_velocity(v, w, p[:3], x0), atol=1e-4)


def _random_quats(rng, n=64):
    from fluidmanip.geometry import pose as pose_math

    return pose_math.quat_normalize(rng.normal(size=(n, 4)))


def test_numpy_pose_math_agrees_with_scipy(rng):
    from scipy.spatial.transform import Rotation

    from fluidmanip.geometry import pose as pose_math

    q, r = _random_quats(rng), _random_quats(rng)
    v = rng.normal(size=(64, 3))
    R = Rotation.from_quat(q)
    np.testing.assert_allclose(pose_math.quat_rotate(q, v), R.apply(v), atol=1e-12)
    np.testing.assert_allclose(pose_math.quat_to_matrix(q), R.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(pose_math.quat_from_matrix(R.as_matrix()), q, atol=1e-12)  # both canonical: w >= 0
    np.testing.assert_allclose(pose_math.quat_mul(q, r), pose_math.quat_normalize((R * Rotation.from_quat(r)).as_quat()) *
                               np.sign(pose_math.quat_mul(q, r)[:, 3:4]), atol=1e-12)
    rv = rng.normal(size=(64, 3))
    np.testing.assert_allclose(pose_math.quat_from_rotvec(rv), pose_math.quat_normalize(Rotation.from_rotvec(rv).as_quat()) *
                               np.sign(pose_math.quat_from_rotvec(rv)[:, 3:4]), atol=1e-12)
    np.testing.assert_allclose(pose_math.quat_to_rotvec(q), Rotation.from_quat(q).as_rotvec(), atol=1e-9)
    from scipy.spatial.transform import Slerp

    for t in (0.0, 0.3, 1.0):
        ref = np.array([Slerp([0.0, 1.0], Rotation.from_quat([a, b if a @ b >= 0 else -b]))([t]).as_quat()[0]
                        for a, b in zip(q[:8], r[:8])])
        np.testing.assert_allclose(pose_math.slerp(q[:8], r[:8], t), pose_math.quat_normalize(ref), atol=1e-9)


def test_torch_pose_math_agrees_with_scipy(rng):
    import torch
    from scipy.spatial.transform import Rotation

    from fluidmanip.geometry import pose as pose_math
    from fluidmanip.geometry import torch_pose

    q, r = _random_quats(rng), _random_quats(rng)
    v = rng.normal(size=(64, 3))
    pos = rng.normal(size=(64, 3))
    pose = np.concatenate([pos, q], -1)
    T = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    R = Rotation.from_quat(q)
    np.testing.assert_allclose(torch_pose.quat_rotate(T(q), T(v)).numpy(), R.apply(v), atol=1e-12)
    np.testing.assert_allclose(torch_pose.apply(T(pose), T(v)).numpy(), R.apply(v) + pos, atol=1e-12)
    np.testing.assert_allclose(torch_pose.apply_inverse(T(pose), T(v)).numpy(), R.inv().apply(v - pos), atol=1e-12)
    prod = torch_pose.quat_mul(T(q), T(r)).numpy()
    np.testing.assert_allclose(prod * np.sign(prod[:, 3:4]), pose_math.quat_normalize((R * Rotation.from_quat(r)).as_quat()), atol=1e-12)
    rv = rng.normal(size=(64, 3))
    got = torch_pose.quat_from_rotvec(T(rv)).numpy()
    np.testing.assert_allclose(got * np.sign(got[:, 3:4]), pose_math.quat_normalize(Rotation.from_rotvec(rv).as_quat()), atol=1e-12)
    np.testing.assert_allclose(torch_pose.quat_to_rotvec(T(q)).numpy(), Rotation.from_quat(q).as_rotvec(), atol=1e-9)
