"""Scene families build, and a full 415-frame training pour keeps every particle out of every wall."""

import numpy as np
import pytest

from fluidmanip.evaluation.metrics import leak_fraction
from fluidmanip.geometry.query import BodyMesh
from fluidmanip.groundtruth.params import PBFParams
from fluidmanip.groundtruth.solver import simulate
from fluidmanip.scenes.families import FAMILIES, generate_config
from fluidmanip.scenes.scene_config import build_scene


@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_family_builds_reproducibly(name):
    a = generate_config(name, 5, 2)
    b = generate_config(name, 5, 2)
    assert a == b and generate_config(name, 5, 3) != a
    scene = build_scene(a, 0.006, 0.003)
    assert scene.frames == 415 and len(scene.particles) >= 800
    assert np.isfinite(scene.poses).all()
    np.testing.assert_allclose(np.linalg.norm(scene.poses[..., 3:], axis=-1), 1.0, atol=1e-9)
    bodies = [None if o.plane else BodyMesh(o.vertices, o.faces) for o in scene.objects]
    assert leak_fraction(scene.particles[None], scene.poses[:1], bodies, [o.plane for o in scene.objects])[0] == 0.0
    # Objects never start inside one another's liquid: every particle is at least r_s from all surfaces.


def test_rotation_half_pour_half_spill():
    pours = [generate_config("rotation", 0, i).info["pour"] for i in range(40)]
    assert 10 <= sum(pours) <= 30


@pytest.mark.slow
def test_full_pour_has_no_leaks_and_conserves_particles():
    params = PBFParams()
    idx = next(i for i in range(20) if generate_config("rotation", 1, i).info["pour"])
    scene = build_scene(generate_config("rotation", 1, idx), params.spacing, params.rest_separation)
    traj = simulate(scene, params)
    assert traj.shape == (415, len(scene.particles), 3) and np.isfinite(traj).all()
    bodies = [None if o.plane else BodyMesh(o.vertices, o.faces) for o in scene.objects]
    planes = [o.plane for o in scene.objects]
    leaks = leak_fraction(traj[::3], scene.poses[::3], bodies, planes)
    assert leaks.max() == 0.0
    # The liquid left the jug: it poured (the test would be empty if it stayed inside).
    assert np.median(traj[-1, :, 2]) < np.median(traj[0, :, 2]) - 0.03


def test_two_jugs_split_into_solo_scenes():
    from fluidmanip.scenes.scene_config import solo_configs

    cfg = generate_config("two_jugs", 0, 0)
    both = build_scene(cfg, 0.006, 0.003)
    solos = [build_scene(c, 0.006, 0.003) for c in solo_configs(cfg)]
    assert [len(s.particles) for s in solos] == [1000, 1000]
    np.testing.assert_array_equal(np.concatenate([s.particles for s in solos]), both.particles)
    np.testing.assert_array_equal(solos[0].poses, both.poses)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(FAMILIES))
def test_family_motion_fits_a_shorter_episode(name):
    """`generate --frames 200` works for every family: the motion is cut, so its frames are the long episode's first
    (random jerks aside, which are drawn within the episode's length)."""
    from fluidmanip.scenes.scene_config import initial_pose
    from fluidmanip.scenes.motions import make_motion

    compared = 0
    for episode in range(4):
        cfg = generate_config(name, 2, episode)
        for obj in cfg.objects:
            if obj.motion is not None:
                cut = make_motion(obj.motion, initial_pose(obj), 200, cfg.dt)
                if not obj.motion.get("noise"):
                    np.testing.assert_array_equal(cut, make_motion(obj.motion, initial_pose(obj), cfg.frames, cfg.dt)[:200])
                    compared += 1
    assert compared > 0


def test_scooping_builds_at_200_frames():
    """The path of `fluidmanip generate --scene scooping --frames 200` (keys reach frame ~280): it builds, cut at 200."""
    from fluidmanip.data.generate import episode_config

    cfg = episode_config({"kind": "family", "name": "scooping"}, 2, 0, 0.006, 200)
    assert max(k[0] for k in cfg.objects[-1].motion["keys"]) > 200
    scene = build_scene(cfg, 0.006, 0.003)
    assert scene.frames == 200
    full = build_scene(generate_config("scooping", 2, 0), 0.006, 0.003)
    np.testing.assert_array_equal(scene.poses, full.poses[:200])
