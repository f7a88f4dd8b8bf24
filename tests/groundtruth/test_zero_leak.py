"""The ground truth's zero-leak claim on every scene family: no particle is ever inside a solid or below a floor.

Short runs (the first 40 frames of episode 0, seed 3, as `fluidmanip generate --frames 40` writes them): in
every family the objects move within these frames (checked), and the leak count at every frame is exactly 0.
"""

import numpy as np
import pytest

from fluidmanip.data import generate as generation
from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.evaluation.metrics import inside_solids
from fluidmanip.geometry.query import BodyMesh
from fluidmanip.scenes.families import FAMILIES

FRAMES = 40


@pytest.mark.slow
@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_no_particle_ever_enters_a_solid(family, tmp_path):
    out = tmp_path / f"{family}.h5"
    assert generation.generate(family, 1, 3, out, frames=FRAMES, progress=False)["complete"]
    with EpisodeFile(out) as ef:
        ep = ef.load(0)
    assert ep.positions.shape[0] == FRAMES and np.isfinite(ep.positions).all()
    # Something happens: some object turns by 0.1 rad or moves by 5 mm within the window.
    q = ep.poses[:, :, 3:]
    turn = float((2.0 * np.arccos(np.clip(np.abs(np.sum(q * q[:1], -1)), 0.0, 1.0))).max())  # angle from frame 0
    shift = np.abs(ep.poses[:, :, :3] - ep.poses[:1, :, :3]).max()
    assert turn > 0.1 or shift > 0.005, (turn, shift)
    planes = [o.plane for o in ep.objects]
    bodies = [None if o.plane else BodyMesh(*ep.mesh_of(k)) for k, o in enumerate(ep.objects)]
    walls, floors = inside_solids(ep.positions, ep.poses, bodies, planes)
    assert int(walls.sum()) == 0 and int(floors.sum()) == 0, (np.nonzero(walls.any(1))[0], np.nonzero(floors.any(1))[0])
