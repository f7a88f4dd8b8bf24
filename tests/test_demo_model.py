"""The shipped demo model's accuracy on a fixed short episode: the held-out pour's first 30 frames.

Its Chamfer distance there is 2.03 mm averaged over the 30 frames and 3.57 mm at the last frame (the copied
frames 0..5 included, as the demo reports it). The model shipped before it, with the liquid-liquid offsets
reversed, gave 17.7 mm and 56.2 mm on the same frames, so the bounds below (about 20 % and 30 % above the shipped
model's values; the rollout is deterministic on a CPU, the margins absorb a change of thread count) catch such a
bug. Retraining the demo model means measuring these two numbers again.
"""

import numpy as np
import pytest
import yaml

from fluidmanip.typed_config import to_dict
from fluidmanip.demo import DEMO_CHECKPOINT, DEMO_SEED, held_out_pour

FRAMES = 30
MEAN_MM, LAST_MM = 2.45, 4.65


@pytest.mark.slow
@pytest.mark.skipif(not DEMO_CHECKPOINT.is_file(), reason="the shipped demo model is not built yet")
def test_shipped_model_tracks_the_held_out_pour(tmp_path):
    from fluidmanip.checkpoint import simulator_from_checkpoint
    from fluidmanip.data.episodes import EpisodeFile
    from fluidmanip.data.generate import generate
    from fluidmanip.evaluation.metrics import chamfer_curve
    from fluidmanip.rollout import rollout

    scene = tmp_path / "pour.yaml"
    scene.write_text(yaml.safe_dump(to_dict(held_out_pour(DEMO_SEED, FRAMES)), sort_keys=False))
    generate(str(scene), 1, DEMO_SEED, tmp_path / "pour.h5", progress=False)
    with EpisodeFile(tmp_path / "pour.h5") as ef:
        ep = ef.load(0)
    sim, _ = simulator_from_checkpoint(DEMO_CHECKPOINT)
    sim.set_meshes([ep.mesh_of(k) for k in range(len(ep.objects))], [o.kinematic for o in ep.objects],
                   [o.plane for o in ep.objects])
    pred, _ = rollout(sim, ep.positions, ep.poses)
    curve = 1000.0 * chamfer_curve(pred, ep.positions)
    assert curve.shape == (FRAMES,) and np.all(curve[:6] == 0.0)
    # The liquid moves by much more than the bound over these frames: a model that stood still would fail.
    assert 1000.0 * np.abs(ep.positions[-1] - ep.positions[5]).max() > 2 * LAST_MM
    assert curve.mean() < MEAN_MM and curve[-1] < LAST_MM, (curve.mean(), curve[-1])
