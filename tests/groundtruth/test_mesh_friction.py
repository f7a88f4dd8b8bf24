"""Wall friction against a mesh wall (not a floor plane): one particle sliding down a tilted slab mesh.

The plane incline of :func:`fluidmanip.groundtruth.validation.incline` only reaches the plane collision; the
containers of every scene are meshes, whose contacts go through the mesh collision. A short slide (0.3 s) on a
tilted box mesh follows the same law ``v = g (sin a - mu cos a) (1 - exp(-k t)) / k`` as on a plane.
"""

import math
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from fluidmanip.geometry import pose as pose_math
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.groundtruth.solver import simulate
from fluidmanip.scenes.scene import ObjectType, Scene, SceneObject

G = 9.81
ANGLE = math.radians(30.0)
SECONDS = 0.3


def slide_on_mesh(params: PBFParams) -> tuple[float, float, np.ndarray]:
    """Speed after ``SECONDS`` of one particle released on a 30 degree slab mesh (top face through the body
    origin), the law's speed, and the particle's body-frame positions ``[T, 3]``."""
    slab = trimesh.creation.box([1.0, 0.3, 0.02])
    slab.apply_translation([0.0, 0.0, -0.01])
    pose = pose_math.make_pose([0, 0, 0], pose_math.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.array(ANGLE)))
    frames = int(round(SECONDS * 60)) + 1
    start = pose_math.apply(pose, np.array([[-0.3, 0.0, params.rest_separation]]))
    obj = SceneObject("slab", "slab", np.asarray(slab.vertices, np.float32), np.asarray(slab.faces, np.int32),
                      ObjectType.STATIONARY, False)
    poses = np.broadcast_to(pose, (frames, 1, 7)).copy()
    traj = simulate(Scene("mesh_incline", (obj,), poses, start.astype(np.float32), settle_frames=0), params)
    v = float(np.linalg.norm(traj[-1, 0] - traj[-2, 0]) * 60.0)
    k, mu = params.friction, params.coulomb
    drive = max(G * (math.sin(ANGLE) - mu * math.cos(ANGLE)), 0.0)
    t = SECONDS - 0.5 / 60.0  # a frame's displacement is the mean velocity over that frame
    law = drive * (t if k == 0 else (1 - math.exp(-k * t)) / k)
    return v, law, pose_math.apply_inverse(pose, traj[:, 0].astype(np.float64))


@pytest.mark.parametrize("drag, mu", [(4.0, 0.0), (0.0, 0.3), (0.0, 0.0)])
def test_mesh_wall_friction_follows_the_incline_law(drag, mu):
    """Drag and Coulomb friction act on a mesh contact as the law says; a frictionless mesh lets it slide freely
    (g sin a t: 1.43 m/s after 0.29 s, against 0.84 m/s with a drag of 4 / s and 0.69 m/s with mu = 0.3)."""
    params = replace(PBFParams(), friction=drag, coulomb=mu, film_coulomb=0.0)
    v, law, local = slide_on_mesh(params)
    assert v == pytest.approx(law, rel=0.03)
    # It slides along the surface, in contact: at the rest separation above the top face, down the slope (+x).
    np.testing.assert_allclose(local[:, 2], params.rest_separation, atol=2e-4)
    assert local[-1, 0] > local[0, 0] + 0.01
