"""The training loop: one-step acceleration loss, Adam, exponential learning-rate decay, checkpoints,
TensorBoard, and DistributedDataParallel under ``torchrun``.

Each step draws ``batch_size`` random windows (per rank), noises their input velocities, builds one
disjoint graph and minimises the mean squared error between predicted and target normalized
accelerations of the liquid particles.
"""

from __future__ import annotations

import copy
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist

from fluidmanip.typed_config import dump_yaml, to_dict
from fluidmanip.data.statistics import fit_normalizers
from fluidmanip.data.windows import EpisodeSet, noisy_inputs
from fluidmanip.errors import ConfigError
from fluidmanip.evaluation.metrics import chamfer_curve
from fluidmanip.graph.build import batch_graphs
from fluidmanip.models.registry import build_model, get_variant
from fluidmanip.simulator import GraphSettings, LearnedSimulator, gravity_tensor, make_graph, prepare_meshes
from fluidmanip import checkpoint
from fluidmanip.atomic import remove_stale_temporaries
from fluidmanip.files import write_text
from fluidmanip.training.selection import best_of, load_screen, screen
from fluidmanip.training.train_config import TrainConfig


def learning_rate(cfg: TrainConfig, step: int) -> float:
    """``lr_init`` decaying exponentially to ``lr_final`` at ``cfg.steps``."""
    frac = min(step / max(cfg.steps, 1), 1.0)
    return cfg.lr_init * (cfg.lr_final / cfg.lr_init) ** frac


def _distributed() -> tuple[int, int]:
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        backend = "nccl" if torch.cuda.is_available() and os.environ.get("FLUIDMANIP_BACKEND") != "gloo" else "gloo"
        dist.init_process_group(backend)
    if dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def _device(cfg: TrainConfig) -> torch.device:
    if cfg.device.startswith("cuda") and "LOCAL_RANK" in os.environ:
        return torch.device(f"cuda:{int(os.environ['LOCAL_RANK'])}")
    return torch.device(cfg.device)


HEAD_RADIUS = 1.5  # head_feature's column radius in spacings (one lattice layer weighs 2.28 there)


def settings_for(cfg: TrainConfig, spacing: float, gravity_frame: tuple[float, float, float] | None = None) -> GraphSettings:
    """Graph settings of a run on data of ``spacing`` (m) whose gravity per frame^2 is ``gravity_frame`` (m)."""
    graph = dict(get_variant(cfg.model).graph)
    if (cfg.invariant_features or cfg.contact_growth or cfg.density_feature or cfg.signed_walls or cfg.linear_skip
            or cfg.floor_catch or cfg.pairwise or cfg.head_feature) and graph.get("kind") == "baseline":
        raise ConfigError(f"invariant_features, contact_growth, density_feature, head_feature, signed_walls, floor_catch, pairwise and linear_skip apply to the full and ablated models, "
                          f"not {cfg.model!r}")
    from fluidmanip.graph.build import lattice_column, lattice_density

    if cfg.gravity_given and gravity_frame is None:
        raise ConfigError("gravity_given needs the data's gravity and frame time")
    return GraphSettings(r_liquid=cfg.r_liquid * spacing, r_object=cfg.r_object * spacing,
                         surface_velocity=cfg.surface_velocity or cfg.invariant_features, invariant=cfg.invariant_features,
                         contact_growth=cfg.contact_growth, gravity=gravity_frame if cfg.gravity_given else None,
                         density_rest=lattice_density(cfg.r_liquid) if cfg.density_feature else None,
                         signed_walls=cfg.signed_walls, floor_catch=cfg.floor_catch,
                         acceleration_lags=cfg.acceleration_lags,
                         head_radius=HEAD_RADIUS * spacing if cfg.head_feature else None,
                         head_norm=lattice_column(HEAD_RADIUS) if cfg.head_feature else 1.0,
                         support_memory=cfg.support_memory, memory_lags=cfg.support_memory_lags,
                         memory_clip=cfg.support_memory_clip * float(np.linalg.norm(gravity_frame)) if cfg.support_memory else 0.0,
                         memory_smooth=cfg.support_memory_smooth, wall_entry=cfg.wall_entry, **graph)


def model_args_for(cfg: TrainConfig, settings: GraphSettings) -> dict:
    """Size arguments of the network (saved in checkpoints)."""
    from fluidmanip.graph.build import HISTORY

    args = {"latent": cfg.latent, "steps": cfg.processor_steps, "layers": cfg.mlp_layers,
            "ol_dim": (11 if settings.surface_velocity else 8) + (1 if settings.signed_walls else 0)}
    if settings.invariant:
        lags = HISTORY - 1 if settings.acceleration_lags is None else settings.acceleration_lags
        args.update(liquid_dim=3 * lags, ll_dim=7)
    if settings.support_memory:
        args["support_memory"] = args["liquid_dim"]  # the six memory columns follow the accelerations
        args["liquid_dim"] += 6
        args["support_memory_init"] = cfg.support_memory_init
    if settings.density_rest is not None:
        args["liquid_dim"] = args.get("liquid_dim", 3 * HISTORY) + 1
    if settings.head_radius is not None:
        args["liquid_dim"] = args.get("liquid_dim", 3 * HISTORY) + 1
    if cfg.linear_skip:
        args["linear_skip"] = True
    if cfg.pairwise:
        args["pairwise"] = True
    if cfg.wall_force != "free":
        args["wall_force"] = cfg.wall_force
    if cfg.acceleration_skip:
        args["acceleration_skip"] = HISTORY - 1 if settings.acceleration_lags is None else settings.acceleration_lags
        if cfg.acceleration_skip_init:
            args["acceleration_skip_init"] = cfg.acceleration_skip_init
        if cfg.acceleration_skip_clip:
            # in g in the config, in m / frame^2 (the lags' units) in the model
            args["acceleration_skip_clip"] = cfg.acceleration_skip_clip * float(torch.linalg.norm(torch.as_tensor(settings.gravity)))
        if cfg.acceleration_skip_gate:
            args["acceleration_skip_gate"] = True
        if cfg.acceleration_skip_smooth:
            args["acceleration_skip_smooth"] = True
    if cfg.bounded_drag:
        args["bounded_drag"] = True
    if cfg.wall_barrier:
        args["wall_barrier"] = True
    if cfg.head_scaled:
        args["head_scaled"] = True  # the head is the last liquid feature (build_graph appends it last)
    return args


def warm_start(model: torch.nn.Module, path: str | Path, variant: str, apply: bool = True) -> tuple[int, int]:
    """Copy into ``model`` (of registry name ``variant``) the tensors (weights and normalizer statistics) of
    checkpoint ``path`` that match by name and shape; the others keep their fresh values (``apply=False`` only
    checks). Returns (copied, left fresh); DataError for a file that is no checkpoint, ConfigError for one of
    another variant or one that shares no tensor with the model."""
    saved = checkpoint.load(path)  # refuses a file without model weights, variant or sizes
    if saved["variant"] != variant:
        raise ConfigError(f"init_from: {path} holds a {saved['variant']!r} model, this run trains {variant!r}; "
                          "warm-start from a checkpoint of the same model")
    own = model.state_dict()
    same = {k: v for k, v in saved["model"].items() if k in own and tuple(v.shape) == tuple(own[k].shape)}
    if not same:
        raise ConfigError(f"init_from: {path} shares no tensor of the same name and shape with this {type(model).__name__}; "
                          "warm-start from a checkpoint of the same model family and width")
    if apply:
        model.load_state_dict(same, strict=False)
    return len(same), len(own) - len(same)


def unrolled_inputs(model, episodes: EpisodeSet, settings: GraphSettings, i: int, t: int, unroll: int, noise_std: float,
                    generator: torch.Generator, noise_correction: float = 0.0,
                    drift_std: float = 0.0, compression: float = 0.0, spacing: float = 0.0,
                    lag_offset_std: float = 0.0, intrusion: float = 0.0,
                    restore_pole: float | None = None, intrusion_ramp: int = 0,
                    drift_walls: bool = False, drift_correction: float = 1.0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Pushforward: the noisy window of episode ``i`` at frame ``t`` rolled ``unroll`` learned steps forward
    without gradient, so the loss step sees the model's own drift.

    Returns input positions ``[H + 1, N, 3]`` (frames t+u-H .. t+u), their poses ``[H + 1, Q, 7]`` and the
    acceleration ``[N, 3]`` that takes the last (drifted) position to the true position at t+u+1.
    """
    from fluidmanip.graph.build import HISTORY
    from fluidmanip.integrator import acceleration
    from fluidmanip.simulator import advance

    w = episodes.window(i, t)
    x, a = noisy_inputs(w, noise_std, generator, noise_correction, drift_std, compression, spacing, lag_offset_std,
                        intrusion, settings.r_object if intrusion > 0 or drift_walls else 0.0, restore_pole,
                        intrusion_ramp, drift_walls, drift_correction)
    if unroll == 0:
        return x, w.poses, a
    poses = episodes.poses[i]
    inner = model.module if hasattr(model, "module") else model
    with torch.no_grad():
        for j in range(unroll):
            x, _ = advance(inner, settings, w.meshes, x, poses[t - HISTORY + 1 + j:t + 1 + j], poses[t + 1 + j])
    x = x.detach()
    return x, poses[t - HISTORY + 1 + unroll:t + unroll + 2], acceleration(episodes.positions[i][t + unroll + 1], x[-1], x[-2])


def batch_loss(model, episodes: EpisodeSet, settings: GraphSettings, noise_std: float, windows: list[tuple],
               generator: torch.Generator, loss: str = "mse", huber_delta: float = 1.0,
               noise_correction: float = 0.0, drift_std: float = 0.0, compression: float = 0.0,
               spacing: float = 0.0, lag_offset_std: float = 0.0, intrusion: float = 0.0,
               restore_pole: float | None = None, intrusion_ramp: int = 0, drift_walls: bool = False,
               drift_correction: float = 1.0) -> torch.Tensor:
    """Mean squared error (or Huber loss) of normalized accelerations over ``windows``: ``(episode, frame)``
    or ``(episode, frame, unroll)`` (pushforward, :func:`unrolled_inputs`)."""
    graphs, targets = [], []
    for win in windows:
        i, t = win[0], win[1]
        unroll = win[2] if len(win) > 2 else 0
        x, poses, a = unrolled_inputs(model, episodes, settings, i, t, unroll, noise_std, generator, noise_correction,
                                      drift_std, compression, spacing, lag_offset_std, intrusion, restore_pole,
                                      intrusion_ramp, drift_walls, drift_correction)
        graphs.append(make_graph(settings, x, poses, episodes.meshes[i]))
        g = gravity_tensor(settings, a)
        targets.append(a if g is None else a - g)
    g = batch_graphs(graphs)
    inner = model.module if hasattr(model, "module") else model
    pred = model(g)
    target = inner.target(torch.cat(targets))
    if loss == "huber":
        # Scaled so that it equals the squared error below the switch point.
        return 2.0 * torch.nn.functional.huber_loss(pred, target, delta=huber_delta)
    return torch.mean((pred - target) ** 2)


def sample_window(episodes: EpisodeSet, rng: np.random.Generator, max_unroll: int) -> tuple[int, int, int]:
    """A random ``(episode, frame, unroll)``; the unroll is uniform in ``0 .. max_unroll`` and the frame leaves room for it."""
    from fluidmanip.graph.build import HISTORY

    unroll = int(rng.integers(max_unroll + 1)) if max_unroll > 0 else 0
    i = int(rng.integers(len(episodes)))
    last = episodes.frames(i) - 2 - unroll
    if last < HISTORY:
        unroll, last = 0, episodes.frames(i) - 2
    return i, int(rng.integers(HISTORY, last + 1)), unroll


@torch.no_grad()
def update_average(average: torch.nn.Module, model: torch.nn.Module, decay: float) -> None:
    """One step of the weights' exponential moving average: ``w_avg <- decay w_avg + (1 - decay) w``.

    Buffers (the normalizers, fitted once before training) are copied, not averaged.
    """
    for a, w in zip(average.parameters(), model.parameters()):
        a.lerp_(w, 1.0 - decay)
    for a, w in zip(average.buffers(), model.buffers()):
        a.copy_(w)


@torch.no_grad()
def validate(model, valid: EpisodeSet, settings: GraphSettings, cfg: TrainConfig, device) -> dict:
    rng = np.random.default_rng(12345)
    gen = torch.Generator().manual_seed(12345)
    model.eval()
    one_step = float(np.mean([batch_loss(model, valid, settings, 0.0, [valid.sample(rng)], gen).item()
                              for _ in range(cfg.valid_windows)]))
    sim = LearnedSimulator(model, settings, device)
    sim.meshes = valid.meshes[0]
    from fluidmanip.rollout import rollout

    frames = min(cfg.valid_rollout_frames, valid.frames(0))
    pos = valid.positions[0][:frames].cpu().numpy()
    pred, _ = rollout(sim, pos, valid.poses[0][:frames].cpu().numpy(), frames)
    model.train()
    return {"one_step_mse": one_step, "rollout_chamfer_m": float(np.mean(chamfer_curve(pred, pos)))}


def _check_resumable(path: Path, ckpt: dict, cfg: TrainConfig, model_args: dict, graph: dict, world: int) -> None:
    """Raise ConfigError unless ``cfg`` builds the network and graphs the checkpoint at ``path`` was trained with."""
    import json

    def plain(d: dict) -> dict:  # tuples vs lists, as a checkpoint stores them
        return json.loads(json.dumps(d))

    saved = ckpt.get("config", {})
    diffs = []
    if ckpt["variant"] != cfg.model:
        diffs.append(f"model {ckpt['variant']!r} (now {cfg.model!r})")
    for old, new in ((ckpt["model_args"], model_args), (ckpt["graph"], graph)):
        old, new = plain(old), plain(new)
        diffs += [f"{k} {old.get(k)!r} (now {new.get(k)!r})" for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]
    if diffs:
        names = [k for k in to_dict(cfg) if saved.get(k) != to_dict(cfg)[k] and k not in ("steps", "out")]
        hint = f" (config keys that differ: {', '.join(names)})" if names else ""
        raise ConfigError(f"--resume: {path} was trained with {'; '.join(diffs[:4])}{hint}; resume with the run's own "
                          f"settings ({path.parent / 'config.yaml'}) or start a new run in another out")
    if float(saved.get("ema", 0.0)) != cfg.ema or (cfg.ema and "trained" not in ckpt):
        raise ConfigError(f"--resume: {path} was trained with ema {saved.get('ema', 0.0)} (now {cfg.ema}); the moving "
                          "average cannot be switched within a run: resume with the run's own ema or start a new run")
    for key in ("optimizer", "step", "rng"):
        if key not in ckpt:
            raise ConfigError(f"--resume: {path} holds no {key!r} (a model-only checkpoint); start a new run in another out")
    if len(ckpt["rng"]) != world:
        raise ConfigError(f"--resume: {path} was written by {len(ckpt['rng'])} process(es), this run has {world}; "
                          "resume with the same number of processes")
    if int(ckpt.get("step", 0)) > cfg.steps:
        raise ConfigError(f"--resume: {path} is at step {ckpt['step']}, past steps = {cfg.steps}; raise steps to continue")


@dataclass
class TrainResult:
    checkpoint: Path  # the last checkpoint written
    model: torch.nn.Module  # this rank's model (not wrapped)
    step: int  # steps done
    best: dict | None = None  # select_every: the best screen so far ({"step", "chamfer_mm", ...}, its weights in OUT/best.pt)


def _check_optimizer_state(optimizer: torch.optim.Optimizer, path: Path) -> None:
    """Refuse optimizer moments that do not fit their parameters.

    ``Optimizer.load_state_dict`` pairs saved moments with parameters by position only, so a model whose parameters
    were registered in another order loads without complaint and fails (or silently mixes moments) at the first step.
    """
    for group in optimizer.param_groups:
        for p in group["params"]:
            state = optimizer.state.get(p, {})
            moment = state.get("exp_avg")
            if moment is not None and moment.shape != p.shape:
                raise ConfigError(f"--resume: {path} holds optimizer moments of shape {tuple(moment.shape)} for a "
                                  f"parameter of shape {tuple(p.shape)}: the model's parameters are not in the order "
                                  "they were saved in; resume with the code version that wrote the checkpoint")


def train(cfg: TrainConfig, resume: bool = False, progress: bool = True, stop_after: int | None = None) -> TrainResult:
    """Run (or resume from ``OUT/checkpoint.pt``) training.

    ``stop_after`` ends this run after that many total steps with a checkpoint, as a time-boxed job
    would; a later ``resume`` continues exactly where it stopped (same weights, optimizer, sampling).
    """
    out = Path(cfg.out)  # every field was checked by TrainConfig itself
    ckpt_path = out / "checkpoint.pt"
    # Nothing in OUT is touched until every check has passed: a refused run leaves the folder as it was.
    if out.exists() and not out.is_dir():
        raise ConfigError(f"out {out} is a file, not a folder; choose another out")
    if ckpt_path.exists() and not resume:
        raise ConfigError(f"{out} already holds a run ({ckpt_path}); add --resume to continue it, "
                          "or choose another out (--set out=...)")
    if resume and not ckpt_path.exists():
        raise ConfigError(f"--resume: there is no {ckpt_path} to continue; drop --resume to start a new run there")
    rank, world = _distributed()
    device = _device(cfg)
    episodes = EpisodeSet(list(cfg.train), device, cfg.max_episodes)
    valid = EpisodeSet([cfg.valid], device, 1) if cfg.valid else None
    screened = load_screen(cfg.select_data, cfg.select_episodes, cfg.select_frames) if cfg.select_every and rank == 0 else []
    if valid is not None and abs(valid.spacing - episodes.spacing) > 1e-12:
        raise ConfigError(f"valid {cfg.valid} has particle spacing {valid.spacing} m, the training data "
                          f"{episodes.spacing} m; validate on data of the training spacing")
    settings = settings_for(cfg, episodes.spacing, episodes.gravity_frame)
    model_args = model_args_for(cfg, settings)
    ckpt = checkpoint.load(ckpt_path) if resume else None
    if ckpt is not None:
        _check_resumable(ckpt_path, ckpt, cfg, model_args, asdict(settings), world)
    elif cfg.init_from is not None:
        warm_start(build_model(cfg.model, **model_args), cfg.init_from, cfg.model, apply=False)  # refused before OUT is touched
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(ckpt_path)
        write_text(out / "config.yaml", dump_yaml(cfg))
    for eps in [e for e in (episodes, valid) if e is not None]:
        prepared: dict[int, object] = {}  # episodes of one scene layout share their meshes
        for m in eps.meshes:
            if id(m) not in prepared:
                prepared[id(m)] = prepare_meshes(settings, m)
        eps.meshes = [prepared[id(m)] for m in eps.meshes]
    torch.manual_seed(cfg.seed)
    model = build_model(cfg.model, **model_args).to(device)
    noise_std = cfg.noise * episodes.spacing
    lag_offset_std = cfg.lag_offset * float(np.linalg.norm(episodes.gravity_frame)) if cfg.lag_offset else 0.0
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr_init)
    rng = np.random.default_rng([cfg.seed, rank])
    gen = torch.Generator().manual_seed(cfg.seed * 1000 + rank)
    step = 0
    selection: list[dict] = []  # the screens so far: {"step", "chamfer_mm", "episodes"} (cfg.select_every)
    average = None  # the weights' moving average (cfg.ema), what checkpoints offer as "model"
    if ckpt is not None:
        model.load_state_dict(ckpt["trained"] if cfg.ema else ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        _check_optimizer_state(optimizer, ckpt_path)
        step = int(ckpt["step"])
        selection = list(ckpt.get("selection", []))
        rng.bit_generator.state = ckpt["rng"][rank]["numpy"]
        gen.set_state(ckpt["rng"][rank]["torch"])
    else:
        fit_normalizers(model, episodes, lambda x, u, m: make_graph(settings, x, u, m), noise_std, cfg.stats_samples, cfg.seed,
                        target_shift=settings.gravity, noise_correction=cfg.noise_correction,
                        drift_std=cfg.drift * episodes.spacing, compression=cfg.compression, spacing=episodes.spacing,
                        lag_offset_std=lag_offset_std, intrusion=cfg.wall_intrusion, band=settings.r_object,
                        restore_pole=cfg.restore_pole, intrusion_ramp=cfg.intrusion_ramp, drift_walls=cfg.drift_walls,
                        drift_correction=cfg.drift_correction)
        if cfg.init_from is not None:
            # After the fit: the normalizers the warm weights were trained with replace the fresh statistics.
            copied, fresh = warm_start(model, cfg.init_from, cfg.model)
            if rank == 0 and progress:
                print(f"init_from {cfg.init_from}: {copied} tensors copied, {fresh} fresh")
    if cfg.ema:
        average = copy.deepcopy(model)
        if ckpt is not None:
            average.load_state_dict(ckpt["model"])
        average.requires_grad_(False)
    train_model = model
    if world > 1:
        for buf in model.buffers():  # every rank uses rank 0's statistics
            dist.broadcast(buf, 0)
        train_model = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
    writer = None
    if rank == 0:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(out / "tensorboard"))
    bar = None
    if progress and rank == 0:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=step, desc=f"train {cfg.model}", unit="step")

    def save(paths=(ckpt_path,)):
        states = [None] * world
        mine = {"numpy": rng.bit_generator.state, "torch": gen.get_state()}
        if world > 1:
            dist.all_gather_object(states, mine)
        else:
            states = [mine]
        if rank == 0:
            weights = {"model": model.state_dict()} if average is None else {"model": average.state_dict(), "trained": model.state_dict()}
            for path in paths:
                checkpoint.save(path, **weights, optimizer=optimizer.state_dict(), step=step, config=to_dict(cfg),
                                variant=cfg.model, model_args=model_args, graph=asdict(settings), rng=states,
                                spacing=episodes.spacing, selection=selection)

    def select() -> bool:
        """Screen the weights a checkpoint offers; True when they are the best so far (OUT/best.pt is due)."""
        scores = screen(model if average is None else average, settings, device, screened)
        selection.append({"step": step, **scores})
        if writer:
            writer.add_scalar("select/chamfer_mm", scores["chamfer_mm"], step)
        best = best_of(selection)
        write_text(out / "selection.json", json.dumps({"best": best, "screens": selection}, indent=1))
        return best["step"] == step

    last = cfg.steps if stop_after is None else min(stop_after, cfg.steps)
    if screened and ckpt is None and cfg.init_from is not None and select():
        # A warm start's own weights are a candidate: a restart can end further off than where it began.
        save((out / "best.pt",))
    train_model.train()
    while step < last:
        for group in optimizer.param_groups:
            group["lr"] = learning_rate(cfg, step)
        windows = [sample_window(episodes, rng, cfg.pushforward if step >= cfg.pushforward_after else 0)
                   for _ in range(cfg.batch_size)]
        loss = batch_loss(train_model, episodes, settings, noise_std, windows, gen, cfg.loss, cfg.huber_delta,
                          cfg.noise_correction, cfg.drift * episodes.spacing, cfg.compression, episodes.spacing,
                          lag_offset_std, cfg.wall_intrusion, cfg.restore_pole, cfg.intrusion_ramp, cfg.drift_walls,
                          cfg.drift_correction)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if average is not None:
            update_average(average, model, cfg.ema)
        step += 1
        if bar:
            bar.update()
            bar.set_postfix(loss=f"{loss.item():.4f}")
        if writer and (step % cfg.log_every == 0 or step == cfg.steps):
            writer.add_scalar("train/loss", loss.item(), step)
            writer.add_scalar("train/lr", learning_rate(cfg, step), step)
        if valid is not None and cfg.valid_every and step % cfg.valid_every == 0 and rank == 0:
            scores = validate(model if average is None else average, valid, settings, cfg, device)
            for k, v in scores.items():
                writer.add_scalar(f"valid/{k}", v, step)
        best = False
        if screened and (step % cfg.select_every == 0 or step == cfg.steps):
            best = select()
        if step % cfg.checkpoint_every == 0 or step == last or best:
            save((ckpt_path, out / "best.pt") if best else (ckpt_path,))
    if bar:
        bar.close()
    if writer:
        writer.close()
    if world > 1:
        dist.barrier()
    return TrainResult(ckpt_path, model, step, best_of(selection))
