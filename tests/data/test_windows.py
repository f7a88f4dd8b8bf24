"""Training windows and their random-walk input noise (`noisy_inputs`), and the loss value they give."""

import numpy as np
import pytest
import torch

from fluidmanip.data.episodes import EpisodeFile
from fluidmanip.data.windows import EpisodeSet, Window, noisy_inputs
from fluidmanip.graph.build import HISTORY
from fluidmanip.integrator import acceleration, next_position

N = 20000  # particles: 60000 noise samples per step, so a sample std is within 0.3 % (1 / sqrt(2n)) of the true one


@pytest.fixture(scope="module")
def window():
    rng = np.random.default_rng(7)
    base = rng.uniform(-0.05, 0.05, (N, 3))
    vel = rng.normal(scale=1e-3, size=(HISTORY + 1, N, 3))
    x = base + np.concatenate([np.zeros((1, N, 3)), vel.cumsum(0)])  # [H + 2, N, 3], a moving liquid
    return Window(torch.tensor(x, dtype=torch.float64), torch.zeros((HISTORY + 1, 1, 7), dtype=torch.float64), None)


def test_the_oldest_input_is_clean_and_the_target_frame_is_not_an_input(window):
    x, _ = noisy_inputs(window, 1e-3, torch.Generator().manual_seed(0))
    assert x.shape == (HISTORY + 1, N, 3)
    torch.testing.assert_close(x[0], window.positions[0], rtol=0, atol=0)
    assert not torch.allclose(x[1], window.positions[1])


def test_noise_is_a_random_walk_whose_last_position_has_std_noise_std(window):
    std = 1e-3
    x, _ = noisy_inputs(window, std, torch.Generator().manual_seed(1))
    noise = x - window.positions[:-1]
    steps = noise[1:] - noise[:-1]  # velocity noise per step, [H, N, 3]
    # Each step's velocity noise: std noise_std / sqrt(H), zero mean, independent of the other steps.
    for s in steps:
        assert float(s.std()) == pytest.approx(std / HISTORY**0.5, rel=0.02)
        assert abs(float(s.mean())) < 0.02 * std
    corr = np.corrcoef(steps.reshape(HISTORY, -1).numpy())
    assert np.abs(corr - np.eye(HISTORY)).max() < 0.02
    # So the last input position's noise (the walk's sum) has std noise_std, and so has the last velocity's
    # noise relative to the oldest frame.
    assert float(noise[-1].std()) == pytest.approx(std, rel=0.02)
    assert float(noise[-2].std()) == pytest.approx(std * ((HISTORY - 1) / HISTORY) ** 0.5, rel=0.02)


def test_integrating_the_target_lands_on_the_clean_next_position_plus_the_last_noise(window):
    x, a = noisy_inputs(window, 1e-3, torch.Generator().manual_seed(2))
    last_noise = x[-1] - window.positions[-2]
    landed = next_position(x[-1], x[-2], a)
    torch.testing.assert_close(landed, window.positions[-1] + last_noise, rtol=0, atol=1e-12)
    # That is not the clean target's acceleration: the model learns to undo the velocity noise.
    clean = acceleration(window.positions[-1], window.positions[-2], window.positions[-3])
    assert float((a - clean).abs().mean()) > 1e-4


def test_no_noise_gives_the_data_and_its_exact_acceleration(window):
    x, a = noisy_inputs(window, 0.0, torch.Generator().manual_seed(3))
    torch.testing.assert_close(x, window.positions[:-1], rtol=0, atol=0)
    torch.testing.assert_close(a, acceleration(window.positions[-1], window.positions[-2], window.positions[-3]),
                               rtol=0, atol=0)


def test_noise_is_drawn_from_the_given_generator_in_the_data_precision(window):
    """The walk is H draws of N x 3 normals from ``generator`` in the positions' dtype, scaled by noise_std / sqrt(H)
    and summed from the oldest frame on."""
    std = 1e-3
    x, _ = noisy_inputs(window, std, torch.Generator().manual_seed(11))
    draws = torch.randn((HISTORY, N, 3), generator=torch.Generator().manual_seed(11), dtype=torch.float64)
    walk = torch.cat([torch.zeros((1, N, 3), dtype=torch.float64), (draws * (std / HISTORY**0.5)).cumsum(0)])
    torch.testing.assert_close(x, window.positions[:-1] + walk, rtol=0, atol=1e-15)


def test_the_same_generator_state_gives_the_same_noise(window):
    a, _ = noisy_inputs(window, 1e-3, torch.Generator().manual_seed(4))
    b, _ = noisy_inputs(window, 1e-3, torch.Generator().manual_seed(4))
    c, _ = noisy_inputs(window, 1e-3, torch.Generator().manual_seed(5))
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.equal(a, c)


def test_a_window_is_frames_t_minus_h_to_t_plus_one(tiny_dataset):
    episodes = EpisodeSet([str(tiny_dataset)])
    with EpisodeFile(tiny_dataset) as ef:
        ep = ef.load(1)
    t = 11
    w = episodes.window(1, t)
    np.testing.assert_array_equal(w.positions.numpy(), ep.positions[t - HISTORY:t + 2])
    np.testing.assert_array_equal(w.poses.numpy(), ep.poses[t - HISTORY + 1:t + 2].astype(np.float32))
    rng = np.random.default_rng(0)
    frames = {episodes.sample(rng)[1] for _ in range(300)}
    assert episodes.frames(1) == ep.positions.shape[0] == 30
    assert min(frames) == HISTORY and max(frames) == 30 - 2  # every window has its target frame


def test_loss_is_the_squared_error_of_normalized_accelerations(tiny_dataset):
    """A network that answers 0 has the mean squared normalized target acceleration as its loss."""
    from fluidmanip.models.mlp import Normalizer
    from fluidmanip.simulator import GraphSettings
    from fluidmanip.training.train import batch_loss

    class Zero(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.target = Normalizer(3)
            self.target.set(torch.tensor([1e-5, -2e-5, 3e-5]), torch.tensor([2e-4, 3e-4, 5e-4]))

        def forward(self, g):
            return torch.zeros((g.num_liquid, 3))

    episodes = EpisodeSet([str(tiny_dataset)])
    model = Zero()
    windows = [(0, 7), (1, 12)]
    loss = batch_loss(model, episodes, GraphSettings(0.0108, 0.0144), 0.0, windows, torch.Generator())
    targets = torch.cat([acceleration(*[episodes.positions[i][t + 1 - k] for k in range(3)]) for i, t in windows])
    expected = torch.mean(((targets - model.target.mean) / model.target.std) ** 2)
    torch.testing.assert_close(loss, expected, rtol=1e-6, atol=0)
    assert float(loss) > 1.0  # far from the zero answer: the test sees the targets


@pytest.mark.parametrize("correction", [0.5, 1.0])
def test_correction_removes_that_share_of_the_last_noise(window, correction):
    x, a = noisy_inputs(window, 1e-3, torch.Generator().manual_seed(6), correction)
    last_noise = x[-1] - window.positions[-2]
    torch.testing.assert_close(next_position(x[-1], x[-2], a), window.positions[-1] + (1.0 - correction) * last_noise,
                               rtol=0, atol=1e-12)


def test_restore_pole_zero_is_the_one_frame_return_of_full_correction(window):
    """p = 0 answers every perturbation as noise_correction 1 (noise) and drift (velocity offset) already do."""
    kw = dict(drift_std=1e-3, compression=0.0)
    x0, a0 = noisy_inputs(window, 1e-3, torch.Generator().manual_seed(11), 1.0, **kw)
    x1, a1 = noisy_inputs(window, 1e-3, torch.Generator().manual_seed(11), 1.0, **kw, restore_pole=0.0)
    torch.testing.assert_close(x1, x0, rtol=0, atol=0)
    torch.testing.assert_close(a1, a0, rtol=0, atol=1e-15)


@pytest.mark.parametrize("pole", [0.3, 0.5])
def test_restore_pole_answers_the_last_two_errors_so_that_they_decay_as_its_power(window, pole):
    x, a = noisy_inputs(window, 1e-3, torch.Generator().manual_seed(12), 1.0, drift_std=5e-4, restore_pole=pole)
    true = window.positions
    e_now, e_before = x[-1] - true[-2], x[-2] - true[-3]
    k, d = (1 - pole) ** 2, 1 - pole**2
    a_true = acceleration(true[-1], true[-2], true[-3])
    torch.testing.assert_close(a, a_true - k * e_now - d * (e_now - e_before), rtol=0, atol=1e-12)
    # A rollout that answers its own errors by this rule: e_{t+1} = 2 e_t - e_{t-1} - K e_t - D (e_t - e_{t-1}),
    # a double pole at p, so the error after 20 frames is about 20 p^19 of the first.
    e = [1.0, 1.0]
    for _ in range(20):
        e.append(2 * e[-1] - e[-2] - k * e[-1] - d * (e[-1] - e[-2]))
    assert abs(e[-1]) < 25 * pole**19
    # The one-frame return (p = 0) turns unstable once over-answered by 4/3; p = 0.5 still holds at twice the gain.
    def grows(k_, d_, gain):
        e = [1.0, 1.0]
        for _ in range(200):
            e.append(2 * e[-1] - e[-2] - gain * (k_ * e[-1] + d_ * (e[-1] - e[-2])))
        return abs(e[-1]) > 1.0
    assert grows(1.0, 1.0, 1.4) and not grows(0.25, 0.75, 2.0)


def test_restore_pole_needs_full_correction(window):
    with pytest.raises(ValueError, match="restore_pole must lie in"):
        noisy_inputs(window, 1e-3, torch.Generator().manual_seed(0), 0.5, restore_pole=0.5)
    with pytest.raises(ValueError, match="restore_pole must lie in"):
        noisy_inputs(window, 1e-3, torch.Generator().manual_seed(0), 1.0, restore_pole=1.0)


def test_drift_shifts_every_input_velocity_by_one_offset_and_keeps_the_target(window):
    x, a = noisy_inputs(window, 0.0, torch.Generator().manual_seed(7), drift_std=1e-3)
    clean = window.positions[:-1]
    torch.testing.assert_close(x[-1], clean[-1], rtol=0, atol=0)  # the last input position stays
    # Frame t-j moves by -j dv, dv drawn from the generator: every input velocity grows by dv.
    dv = torch.randn(3, generator=torch.Generator().manual_seed(7), dtype=torch.float64) * 1e-3
    j = torch.arange(HISTORY, -1, -1, dtype=torch.float64)
    torch.testing.assert_close(x, clean - j[:, None, None] * dv, rtol=0, atol=1e-15)
    dv = (x[1:] - x[:-1]) - (clean[1:] - clean[:-1])  # [H, N, 3]: the same offset everywhere
    torch.testing.assert_close(dv, dv[:1, :1].expand_as(dv), rtol=0, atol=1e-15)
    assert 1e-5 < float(dv[0, 0].abs().max()) < 5e-3  # of order drift_std
    torch.testing.assert_close(next_position(x[-1], x[-2], a), window.positions[-1], rtol=0, atol=1e-15)


def test_no_noise_and_no_drift_draw_nothing(window):
    """With both off, the generator is not advanced: a run's later windows do not depend on the setting's path."""
    gen = torch.Generator().manual_seed(8)
    before = gen.get_state()
    noisy_inputs(window, 0.0, gen, 0.5, 0.0)
    assert torch.equal(gen.get_state(), before)


def test_episode_set_holds_episodes_meshes_and_the_files_gravity(tiny_dataset, tmp_path):
    import shutil

    import h5py

    from fluidmanip.errors import DataError

    both = EpisodeSet([str(tiny_dataset)])
    with EpisodeFile(tiny_dataset) as ef:
        meta, ep = ef.meta, ef.load(0)
    assert len(both) == 2 and both.spacing == pytest.approx(0.006)
    g = np.asarray(meta["gravity"]) * float(meta["dt"]) ** 2
    np.testing.assert_allclose(both.gravity_frame, g, rtol=1e-12)
    assert both.gravity_frame[2] == pytest.approx(-9.81 / 3600.0)
    assert both.meshes[0] is both.meshes[1]  # one scene layout: the meshes are built once
    m = both.meshes[0]
    assert m.kinematic.tolist() == [o.kinematic for o in ep.objects] and m.planes.tolist() == [o.plane for o in ep.objects]
    assert both.positions[0].dtype == torch.float32 and both.poses[0].dtype == torch.float32
    np.testing.assert_array_equal(both.positions[0].numpy(), ep.positions)
    assert both.window(1, 9).meshes is both.meshes[1]
    assert len(EpisodeSet([str(tiny_dataset)], max_episodes=1)) == 1
    assert len(EpisodeSet([str(tiny_dataset), str(tiny_dataset)], max_episodes=3)) == 3
    with pytest.raises(DataError, match=f"no complete episodes in {tiny_dataset}, {tiny_dataset}$"):
        EpisodeSet([str(tiny_dataset), str(tiny_dataset)], max_episodes=0)
    # Another file's objects get their own meshes, even under the same mesh names.
    bigger = tmp_path / "bigger.h5"
    shutil.copy(tiny_dataset, bigger)
    with h5py.File(bigger, "a") as f:
        for key in f["meshes"]:
            f["meshes"][key]["vertices"][...] = 1.1 * f["meshes"][key]["vertices"][()]
    mixed = EpisodeSet([str(tiny_dataset), str(bigger)])
    assert mixed.meshes[2] is not mixed.meshes[0]
    torch.testing.assert_close(mixed.meshes[2].vertices[1], 1.1 * mixed.meshes[0].vertices[1])
    # Another spacing is refused, and so is an episode too short for one window.
    other = tmp_path / "other.h5"
    shutil.copy(tiny_dataset, other)
    with h5py.File(other, "a") as f:
        f.attrs["spacing"] = 0.006 + 1e-9
    with pytest.raises(DataError, match="particle spacing"):
        EpisodeSet([str(tiny_dataset), str(other)])
    for frames in (HISTORY + 1, HISTORY + 2):
        short = tmp_path / f"short{frames}.h5"
        shutil.copy(tiny_dataset, short)
        with h5py.File(short, "a") as f:
            g0 = f["episodes"]["00000"]
            for key in ("positions", "poses"):
                data = g0[key][:frames]
                del g0[key]
                g0[key] = data
            g0.attrs["frames"] = frames
    with pytest.raises(DataError, match=f"has {HISTORY + 1} frames; at least {HISTORY + 2} are needed"):
        EpisodeSet([str(tmp_path / f"short{HISTORY + 1}.h5")])
    one = EpisodeSet([str(tmp_path / f"short{HISTORY + 2}.h5")], max_episodes=1)  # exactly one window
    assert one.frames(0) == HISTORY + 2 and one.window(0, HISTORY).positions.shape[0] == HISTORY + 2


def _column_window(layers: int = 6, side: int = 4, spacing: float = 0.006) -> Window:
    """A still lattice block ``side`` x ``side`` x ``layers`` (bottom layer at z = 0), the same in every frame."""
    g = np.arange(side) * spacing
    block = np.stack(np.meshgrid(g, g, np.arange(layers) * spacing, indexing="ij"), -1).reshape(-1, 3)
    pos = torch.tensor(block, dtype=torch.float64)[None].expand(HISTORY + 2, -1, -1).clone()
    return Window(pos, torch.zeros((HISTORY + 1, 0, 7), dtype=torch.float64), None)


def test_compression_squeezes_each_column_toward_its_bottom_and_the_target_undoes_it():
    """``compression``: every input frame is shifted alike (velocities unchanged), straight down, by a share of a
    spacing per layer below, so the bottom layer stays and the shift grows layer by layer; the target lands on
    the true (unsqueezed) next position. The share is drawn per window, below ``compression``."""
    spacing = 0.006
    w = _column_window(spacing=spacing)
    x, a = noisy_inputs(w, 0.0, torch.Generator().manual_seed(4), compression=0.2, spacing=spacing)
    shift = x - w.positions[:-1]
    torch.testing.assert_close(shift, shift[-1:].expand_as(shift))  # the same in every frame
    assert shift[..., :2].abs().max() == 0 and (shift[..., 2] <= 0).all()
    z = w.positions[0, :, 2]
    layer = torch.round(z / spacing).long()
    mean_shift = torch.stack([shift[-1, layer == k, 2].mean() for k in range(6)])
    assert mean_shift[0].abs() < 1e-12 and (mean_shift[1:].diff() < 0).all()
    s = -mean_shift[3] / (3 * spacing)  # about s per layer below, in spacings
    assert 0.0 < s < 0.2 * 1.1
    torch.testing.assert_close(next_position(x[-1], x[-2], a), w.positions[-1])  # back to the truth
    draws = {float(noisy_inputs(w, 0.0, torch.Generator().manual_seed(k), compression=0.2, spacing=spacing)[0][-1, :, 2].max())
             for k in range(5)}
    assert len(draws) == 5  # a new squeeze for every window
    with pytest.raises(ValueError, match="compression needs the particle spacing"):
        noisy_inputs(w, 0.0, torch.Generator(), compression=0.2)


def test_lag_offset_shifts_every_history_acceleration_alike_and_keeps_the_last_state_and_the_target(window):
    """``lag_offset_std``: every acceleration of the input history gains one offset ``b`` (the same for every particle),
    while the last position, the last velocity and the target acceleration stay those of the data."""
    clean_x, clean_a = noisy_inputs(window, 0.0, torch.Generator().manual_seed(5))
    x, a = noisy_inputs(window, 0.0, torch.Generator().manual_seed(5), lag_offset_std=1e-3)
    torch.testing.assert_close(x[-1], clean_x[-1], rtol=0, atol=0)
    torch.testing.assert_close(x[-1] - x[-2], clean_x[-1] - clean_x[-2], rtol=0, atol=1e-12)
    torch.testing.assert_close(a, clean_a, rtol=0, atol=1e-12)
    acc = x[2:] - 2 * x[1:-1] + x[:-2]
    clean = clean_x[2:] - 2 * clean_x[1:-1] + clean_x[:-2]
    b = (acc - clean)[-1, 0]
    assert b.abs().max() > 1e-5
    torch.testing.assert_close(acc - clean, b.expand_as(acc), rtol=0, atol=1e-9)


def test_wall_intrusion_moves_the_liquid_near_a_wall_into_it_and_the_target_brings_it_back():
    """``intrusion``: particles within the contact band of a wall move towards it, most at the surface and not at all
    beyond the band, alike in every input frame (velocities unchanged); the nearest layer can end inside the solid;
    the target lands on the true next position. The depth is drawn per window, below ``intrusion``."""
    import trimesh

    from fluidmanip.geometry import pose
    from fluidmanip.graph.build import SceneMeshes

    spacing, band = 0.006, 0.0144
    box = trimesh.creation.box([0.2, 0.2, 0.02])  # its top face at z = 0
    meshes = SceneMeshes.from_arrays([(box.vertices - [0, 0, 0.01], box.faces)], [True], dtype=torch.float64)
    column = torch.tensor([[0.0, 0.0, z] for z in (0.5, 1.5, 2.5, 3.5)], dtype=torch.float64) * spacing
    pos = column[None].expand(HISTORY + 2, -1, -1).clone()
    pos[..., 0] += torch.arange(HISTORY + 2, dtype=torch.float64)[:, None] * 1e-3  # sliding along the floor
    poses = torch.tensor(np.tile(pose.make_pose([0, 0, 0.0], [0, 0, 0, 1.0]), (HISTORY + 1, 1, 1)))
    w = Window(pos, poses, meshes)
    x, a = noisy_inputs(w, 0.0, torch.Generator().manual_seed(3), intrusion=1.0, spacing=spacing, band=band)
    shift = x - w.positions[:-1]
    torch.testing.assert_close(shift, shift[-1:].expand_as(shift))  # the same in every frame
    assert shift[..., :2].abs().max() < 1e-12  # along the floor's normal, downwards
    dz = shift[-1, :, 2]
    assert (dz[:2] < 0).all() and -dz[0] > -dz[1] > 0  # most at the surface
    assert dz[2:].abs().max() < 1e-12  # 2.5 and 3.5 spacings up: beyond the band
    d0 = 0.5 * spacing
    s = -dz[0] / (spacing * (1 - d0 / band))  # the window's depth, in spacings
    assert 0 < s < 1.0
    torch.testing.assert_close(-dz[1], s * spacing * (1 - 1.5 * spacing / band))
    torch.testing.assert_close(next_position(x[-1], x[-2], a), w.positions[-1])  # back to the truth
    deep = [float(noisy_inputs(w, 0.0, torch.Generator().manual_seed(k), intrusion=1.0, spacing=spacing,
                               band=band)[0][-1, 0, 2]) for k in range(12)]
    assert len(set(deep)) == 12 and min(deep) < 0  # a new depth per window; some put the lowest particle in the solid
    with pytest.raises(ValueError, match="intrusion needs the particle spacing and the contact band"):
        noisy_inputs(w, 0.0, torch.Generator(), intrusion=1.0, spacing=spacing)
    with pytest.raises(ValueError, match="intrusion needs the particle spacing and the contact band"):
        noisy_inputs(w, 0.0, torch.Generator(), intrusion=1.0, spacing=0.0, band=band)


def test_intrusion_ramp_moves_the_liquid_into_the_wall_within_the_history():
    """``intrusion_ramp`` R: the same last-frame shift as without it, built up over the last R frames (frame t-j by
    ``1 - j / R`` of it, the older frames as they were), the target still back on the truth (restore_pole's too)."""
    import trimesh

    from fluidmanip.geometry import pose
    from fluidmanip.graph.build import SceneMeshes

    spacing, band = 0.006, 0.0144
    box = trimesh.creation.box([0.2, 0.2, 0.02])
    meshes = SceneMeshes.from_arrays([(box.vertices - [0, 0, 0.01], box.faces)], [True], dtype=torch.float64)
    column = torch.tensor([[0.0, 0.0, z] for z in (0.5, 1.5, 2.5)], dtype=torch.float64) * spacing
    pos = column[None].expand(HISTORY + 2, -1, -1).clone()
    poses = torch.tensor(np.tile(pose.make_pose([0, 0, 0.0], [0, 0, 0, 1.0]), (HISTORY + 1, 1, 1)))
    w = Window(pos, poses, meshes)
    kw = dict(intrusion=1.0, spacing=spacing, band=band)
    flat, _ = noisy_inputs(w, 0.0, torch.Generator().manual_seed(3), **kw)
    ramp, a = noisy_inputs(w, 0.0, torch.Generator().manual_seed(3), intrusion_ramp=2, **kw)
    full = flat[-1] - w.positions[-2]
    weights = [float(((ramp[j] - w.positions[j]) * full).sum() / (full * full).sum()) for j in range(HISTORY + 1)]
    np.testing.assert_allclose(weights, [0.0] * (HISTORY - 1) + [0.5, 1.0], atol=1e-12)
    torch.testing.assert_close(next_position(ramp[-1], ramp[-2], a), w.positions[-1])
    _, a_pole = noisy_inputs(w, 0.0, torch.Generator().manual_seed(3), intrusion_ramp=2, correction=1.0,
                             restore_pole=0.0, **kw)
    torch.testing.assert_close(next_position(ramp[-1], ramp[-2], a_pole), w.positions[-1])  # p = 0: the truth at once
    with pytest.raises(ValueError, match="intrusion_ramp must be at least 0"):
        noisy_inputs(w, 0.0, torch.Generator(), intrusion_ramp=-1, **kw)


def test_drift_walls_removes_only_the_offsets_part_into_the_wall():
    """``drift_walls``: near a floor the target removes the drift's downward part, tapered with the distance (all of it
    at the surface, none beyond the band), and keeps its part along the floor; a drift away from the floor and the
    drift of a particle beyond the band are kept whole. With ``restore_pole`` 0 the same parts are kept."""
    import trimesh

    from fluidmanip.data.windows import drift_kept
    from fluidmanip.geometry import pose
    from fluidmanip.graph.build import SceneMeshes

    spacing, band = 0.006, 0.0144
    box = trimesh.creation.box([0.2, 0.2, 0.02])  # its top face at z = 0
    meshes = SceneMeshes.from_arrays([(box.vertices - [0, 0, 0.01], box.faces)], [True], dtype=torch.float64)
    column = torch.tensor([[0.0, 0.0, z] for z in (0.5, 1.5, 3.5)], dtype=torch.float64) * spacing
    pos = column[None].expand(HISTORY + 2, -1, -1).clone()
    pos[..., 0] += torch.arange(HISTORY + 2, dtype=torch.float64)[:, None] * 1e-3  # sliding along the floor
    poses = torch.tensor(np.tile(pose.make_pose([0, 0, 0.0], [0, 0, 0, 1.0]), (HISTORY + 1, 1, 1)))
    w = Window(pos, poses, meshes)
    down = torch.tensor([1e-3, -2e-3, -3e-3], dtype=torch.float64)
    kept = drift_kept(pos[-2], poses[-1], meshes, down, band)
    taper = torch.tensor([1 - 0.5 * spacing / band, 1 - 1.5 * spacing / band, 0.0], dtype=torch.float64)
    expected = down[None].repeat(3, 1)
    expected[:, 2] = down[2] * (1 - taper)  # the part into the floor goes, most of it at the surface
    torch.testing.assert_close(kept, expected, rtol=0, atol=1e-9)  # the distances come in single precision
    up = torch.tensor([1e-3, 0.0, 3e-3], dtype=torch.float64)
    torch.testing.assert_close(drift_kept(pos[-2], poses[-1], meshes, up, band), up[None].expand(3, 3))  # away: kept

    gen = lambda: torch.Generator().manual_seed(5)  # noqa: E731
    x, a = noisy_inputs(w, 0.0, gen(), drift_std=1e-3, drift_walls=True, band=band)
    x_all, a_all = noisy_inputs(w, 0.0, gen(), drift_std=1e-3)
    torch.testing.assert_close(x, x_all, rtol=0, atol=0)  # the same inputs as the plain drift
    dv = (x[-1] - x[-2]) - (w.positions[-2] - w.positions[-3])  # [N, 3] the offset, the same for every particle
    landed = next_position(x[-1], x[-2], a)
    torch.testing.assert_close(landed - w.positions[-1], drift_kept(w.positions[-2], poses[-1], meshes, dv[0], band))
    torch.testing.assert_close(next_position(x[-1], x[-2], a_all), w.positions[-1])  # the plain drift removes all
    _, a_pole = noisy_inputs(w, 0.0, gen(), correction=1.0, drift_std=1e-3, drift_walls=True, band=band, restore_pole=0.0)
    torch.testing.assert_close(a_pole, a)
    _, a_half = noisy_inputs(w, 0.0, gen(), drift_std=1e-3, drift_walls=True, band=band, drift_correction=0.5)
    removed = dv - drift_kept(w.positions[-2], poses[-1], meshes, dv[0], band)
    torch.testing.assert_close(next_position(x[-1], x[-2], a_half) - w.positions[-1], dv - 0.5 * removed)
    with pytest.raises(ValueError, match="drift_walls needs the contact band"):
        noisy_inputs(w, 0.0, gen(), drift_std=1e-3, drift_walls=True)


def test_drift_correction_removes_that_share_of_the_offset(window):
    """``drift_correction`` c: the target lands ``(1 - c) dv`` past the true next position (1: on it; 0: the offset goes
    on), the same inputs drawn; out of [0, 1] it is refused."""
    gen = lambda: torch.Generator().manual_seed(9)  # noqa: E731
    x1, a1 = noisy_inputs(window, 0.0, gen(), drift_std=1e-3)
    dv = (x1[-1] - x1[-2]) - (window.positions[-2] - window.positions[-3])  # [N, 3]
    for c in (0.0, 0.5):
        x, a = noisy_inputs(window, 0.0, gen(), drift_std=1e-3, drift_correction=c)
        torch.testing.assert_close(x, x1, rtol=0, atol=0)
        torch.testing.assert_close(next_position(x[-1], x[-2], a) - window.positions[-1], (1 - c) * dv, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match=r"drift_correction must lie in \[0, 1\]"):
        noisy_inputs(window, 0.0, gen(), drift_std=1e-3, drift_correction=1.5)


def test_compression_moves_each_inner_particle_down_by_its_layers_below_times_the_drawn_share():
    """Inside the block (its columns whole within 1.5 spacings) a particle with k layers below moves down by exactly
    ``s k`` spacings, ``s = compression U(0, 1)`` drawn from the window's generator; the same generator state gives
    the same squeeze."""
    spacing = 0.006
    w = _column_window(spacing=spacing)
    x, _ = noisy_inputs(w, 0.0, torch.Generator().manual_seed(4), compression=0.2, spacing=spacing)
    s = float(torch.rand((), generator=torch.Generator().manual_seed(4))) * 0.2
    p = w.positions[-2]
    inner = ((p[:, :2] / spacing).round().clamp(1, 2) == (p[:, :2] / spacing).round()).all(-1)
    k = (p[:, 2] / spacing).round()
    torch.testing.assert_close((x[-1] - p)[inner, 2], -s * spacing * k[inner], rtol=0, atol=1e-12)
    again, _ = noisy_inputs(w, 0.0, torch.Generator().manual_seed(4), compression=0.2, spacing=spacing)
    torch.testing.assert_close(again, x, rtol=0, atol=0)


def test_compression_reads_the_columns_of_the_last_input_frame():
    """The particle on top of a column at frame t counts its column's layers; at the earlier frames it stood two
    spacings aside, over nothing. The squeeze is the one of frame t's columns, applied to every frame."""
    spacing = 0.006
    column = torch.tensor([[0.0, 0.0, z * spacing] for z in range(4)], dtype=torch.float64)
    pos = column[None].repeat(HISTORY + 2, 1, 1)
    pos[:HISTORY, 3, 0] = 2 * spacing  # the top particle arrives over the column at frame t only
    w = Window(pos, torch.zeros((HISTORY + 1, 0, 7), dtype=torch.float64), None)
    x, _ = noisy_inputs(w, 0.0, torch.Generator().manual_seed(4), compression=0.2, spacing=spacing)
    shift = (x - pos[:-1])[-1, :, 2]
    assert float(shift[3]) < float(shift[2]) < 0  # three layers under it at frame t, not none


def test_lag_offset_is_the_generators_draw_times_its_std(window):
    """The offset ``b`` is ``N(0, 1)`` per axis from the window's generator, in the data's precision, times
    ``lag_offset_std``, added so that frame t-j moves by ``j (j - 1) / 2 b``."""
    x, _ = noisy_inputs(window, 0.0, torch.Generator().manual_seed(5), lag_offset_std=1e-3)
    b = torch.randn(3, generator=torch.Generator().manual_seed(5), dtype=torch.float64) * 1e-3
    j = torch.arange(HISTORY, -1, -1, dtype=torch.float64)
    expected = ((0.5 * j * (j - 1))[:, None, None] * b).expand_as(x)
    torch.testing.assert_close(x - window.positions[:-1], expected, rtol=0, atol=1e-15)


def _moving_floor_window(spacing: float = 0.006):
    """A floor (top face at body z = 0) rising 1 mm a frame under particles that sink 0.5 mm a frame: every frame's
    distances differ. Particles: 0.5 and 1.5 spacings above the floor at frame t, one beyond the band, one inside."""
    import trimesh

    from fluidmanip.geometry import pose
    from fluidmanip.graph.build import SceneMeshes

    box = trimesh.creation.box([0.2, 0.2, 0.02])
    meshes = SceneMeshes.from_arrays([(box.vertices - [0, 0, 0.01], box.faces)], [True], dtype=torch.float64)
    frames = torch.arange(HISTORY + 2, dtype=torch.float64) - HISTORY  # t-H .. t+1 as -H .. 1
    floor_z = 1e-3 * frames  # the floor's height at each frame
    at_t = torch.tensor([[0.0, 0.0, 0.5], [0.03, 0.0, 1.5], [0.06, 0.0, 3.5], [0.09, 0.0, -0.5]],
                        dtype=torch.float64) * torch.tensor([1.0, 1.0, spacing], dtype=torch.float64)
    pos = at_t[None] + torch.stack([torch.zeros_like(frames), torch.zeros_like(frames), -5e-4 * frames], -1)[:, None]
    poses = torch.tensor(np.stack([pose.make_pose([0, 0, float(z)])[None] for z in floor_z[1:]]))  # t-H+1 .. t+1
    return Window(pos, poses, meshes), meshes


def test_drift_walls_reads_the_walls_and_positions_of_frame_t():
    """The kept part is the one of frame t (the particles' last input positions, the objects where the invariant
    features meet them): a particle inside the solid keeps all of the offset, as one beyond the band does."""
    from fluidmanip.data.windows import drift_kept

    spacing, band = 0.006, 0.0144
    w, meshes = _moving_floor_window(spacing)
    x, a = noisy_inputs(w, 0.0, torch.Generator().manual_seed(5), drift_std=2e-3, drift_walls=True, band=band)
    dv = (x[-1] - x[-2]) - (w.positions[-2] - w.positions[-3])
    kept = next_position(x[-1], x[-2], a) - w.positions[-1]
    torch.testing.assert_close(kept, drift_kept(w.positions[-2], w.poses[-2], meshes, dv[0], band))
    into = max(0.0, -float(dv[0, 2]))
    taper = torch.tensor([1 - 0.5 * spacing / band, 1 - 1.5 * spacing / band, 0.0, 0.0], dtype=torch.float64)
    torch.testing.assert_close(kept[:, 2], dv[:, 2] + into * taper, rtol=0, atol=1e-9)
    assert into > 0  # this draw drifts into the floor
    torch.testing.assert_close(kept[:, :2], dv[:, :2])


def test_wall_intrusion_reads_the_walls_and_positions_of_frame_t():
    from fluidmanip.data.windows import wall_shift

    spacing, band = 0.006, 0.0144
    w, meshes = _moving_floor_window(spacing)
    x, _ = noisy_inputs(w, 0.0, torch.Generator().manual_seed(3), intrusion=0.5, spacing=spacing, band=band)
    expected = wall_shift(w.positions[-2], w.poses[-2], meshes, 0.5, spacing, band, torch.Generator().manual_seed(3))
    torch.testing.assert_close(x[-1] - w.positions[-2], expected)
    s = float(torch.rand((), generator=torch.Generator().manual_seed(3))) * 0.5
    torch.testing.assert_close(expected[0, 2], torch.tensor(-s * spacing * (1 - 0.5 * spacing / band), dtype=torch.float64))
    assert float(expected[3].abs().max()) == 0.0  # inside the solid: left alone


def test_a_ramp_of_one_frame_shifts_only_the_last_input():
    import trimesh

    from fluidmanip.geometry import pose
    from fluidmanip.graph.build import SceneMeshes

    spacing, band = 0.006, 0.0144
    box = trimesh.creation.box([0.2, 0.2, 0.02])
    meshes = SceneMeshes.from_arrays([(box.vertices - [0, 0, 0.01], box.faces)], [True], dtype=torch.float64)
    pos = torch.tensor([[0.0, 0.0, 0.5 * spacing]], dtype=torch.float64)[None].repeat(HISTORY + 2, 1, 1)
    poses = torch.tensor(np.tile(pose.make_pose([0, 0, 0.0]), (HISTORY + 1, 1, 1)))
    w = Window(pos, poses, meshes)
    x, _ = noisy_inputs(w, 0.0, torch.Generator().manual_seed(3), intrusion=1.0, spacing=spacing, band=band,
                        intrusion_ramp=1)
    moved = (x - pos[:-1]).abs().amax((1, 2))
    assert float(moved[-1]) > 0 and float(moved[:-1].max()) == 0.0


def test_nearest_walls_sees_every_object_and_every_face():
    """With no objects, no particles or no band every particle gets nothing; a lone particle near a wall is found;
    an object far from every particle does not stop the search before the next one; the face numbered 0 counts."""
    import trimesh

    from fluidmanip.data.windows import nearest_walls
    from fluidmanip.geometry import pose
    from fluidmanip.graph.build import SceneMeshes

    band = 0.0144
    x = torch.tensor([[0.03, 0.01, 0.003]], dtype=torch.float64)  # over one of the top face's two triangles
    box = trimesh.creation.box([0.2, 0.2, 0.02])
    far = trimesh.creation.box([0.01, 0.01, 0.01])
    q = torch.tensor(np.stack([pose.make_pose([0, 0, 0.0]), pose.make_pose([5.0, 0, 0.0])]))
    for shift in range(len(box.faces)):  # every face of the floor in turn numbered 0
        faces = np.roll(box.faces, shift, axis=0)
        meshes = SceneMeshes.from_arrays([(far.vertices, far.faces), (box.vertices - [0, 0, 0.01], faces)],
                                         [True, True], dtype=torch.float64)
        n, d = nearest_walls(x, q[[1, 0]], meshes, band)
        torch.testing.assert_close(n, torch.tensor([[0.0, 0.0, -1.0]], dtype=torch.float64))
        torch.testing.assert_close(d, torch.tensor([0.003], dtype=torch.float64), rtol=0, atol=1e-9)
    for args in ((x, q, None, band), (x[:0], q, meshes, band), (x, q[[1, 0]], meshes, 0.0)):
        n, d = nearest_walls(*args)
        assert n.abs().sum() == 0 and (d == args[3]).all() and n.shape == args[0].shape


def test_drift_walls_without_objects_keeps_the_whole_offset(window):
    x, a = noisy_inputs(window, 0.0, torch.Generator().manual_seed(7), drift_std=1e-3, drift_walls=True, band=0.0144)
    dv = (x[-1] - x[-2]) - (window.positions[-2] - window.positions[-3])
    torch.testing.assert_close(next_position(x[-1], x[-2], a) - window.positions[-1], dv, rtol=0, atol=1e-15)
