"""Training configuration (YAML at the command line, plain arguments inside)."""

from __future__ import annotations

import math
from dataclasses import dataclass

# The shortest validation rollout that predicts a frame: the model's history H + 1 = 6 copied frames
# (fluidmanip.graph.build.HISTORY, not imported here: that module pulls in torch) and one predicted.
_MIN_ROLLOUT_FRAMES = 7
_MAX_LAGS = 4  # accelerations in the invariant liquid features: H - 1 (H = 5)


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on; saved next to its outputs and inside every checkpoint."""

    train: tuple[str, ...]  # training episode files (HDF5 from `fluidmanip generate`)
    valid: str | None = None  # validation episode file (one-step error and a short rollout's Chamfer)
    out: str = "runs/model"  # output folder: checkpoints, TensorBoard logs, the resolved config
    model: str = "full"  # model registry name (fluidmanip.models.registry)
    latent: int = 128  # latent width and MLP hidden width (paper: 128)
    processor_steps: int = 10  # message-passing blocks P (paper: 10)
    mlp_layers: int = 2  # hidden layers per MLP (paper: 2)
    pairwise: bool = False  # full / ablated: accelerations decoded as pair forces (equal and opposite) plus wall forces, so a splash in flight falls at the given gravity (needs invariant_features)
    wall_force: str = "free"  # pairwise: "free" (a wall force is any vector its edge decodes to) or "normal" (along the wall's normal plus drag against relative motion, so walls cannot hold liquid on a slope; needs signed_walls) or "coulomb" (normal plus a tangential hold no stronger than a learned friction coefficient times the push)
    linear_skip: bool = False  # full / ablated: a linear map of the normalized node and liquid-object features added to the output
    r_liquid: float = 1.8  # liquid-liquid radius in particle spacings (settled pours: 12.7 neighbours at 1.75, 18.0 at 2.0; results/radii)
    r_object: float = 2.4  # liquid-object radius in particle spacings (paper's r_ol / r_l = 0.19 / 0.12)
    surface_velocity: bool = False  # add the closest surface point's relative velocity to liquid-object edges
    invariant_features: bool = False  # Galilean-invariant liquid features: accelerations and relative velocities instead of velocities
    contact_growth: bool = False  # the liquid-object radius grows with each particle's last displacement
    gravity_given: bool = False  # the integrator adds gravity; the network predicts the acceleration minus gravity
    signed_walls: bool = False  # liquid-object edges carry the signed distance to the surface, so a particle inside a wall knows the way out
    floor_catch: bool = False  # a particle below the floor's top face keeps an edge to the floor at any depth (features capped at r_object), so it is never lost below it
    acceleration_lags: int | None = None  # invariant features: how many of a particle's newest accelerations it sees (None: all H - 1; 0: none, its motion only relative to neighbours and walls, so a lone particle cannot excite itself)
    head_scaled: bool = False  # pairwise: pressure terms (pair push, wall push) decoded as a part plus a part per layer of head, so a jug's bottom can bear the column above it (needs head_feature)
    acceleration_skip: bool = False  # full / ablated with invariant_features: a per-particle term, one learned scalar per acceleration lag times that lag's a - g (0 in free fall), so liquid at rest can keep its support
    acceleration_skip_init: float = 0.0  # acceleration_skip: the lag weights' sum at initialization, spread evenly (1: a particle starts by keeping its last support; 0: it starts in free fall)
    acceleration_skip_clip: float = 0.0  # acceleration_skip: the longest lag the skip reads, in g (longer lags keep their direction; 0: no limit), so a landing's kick is not carried on
    acceleration_skip_gate: bool = False  # acceleration_skip: each particle's skip scaled by a gate in (0, 1) from its latent, so liquid leaving a wall can drop its last support at once
    acceleration_skip_smooth: bool = False  # acceleration_skip: the skip reads each lag averaged over the particle and its liquid neighbours, so one frame's particle-scale error is not carried on
    support_memory: bool = False  # full / ablated with invariant_features: a particle's last a - g split into the smallest pushes along its pairs (equal and opposite) and the walls' normals, the walls' part turned with the walls, added back: liquid at rest keeps its support, and only walls hold its weight
    support_memory_init: float = 1.0  # support_memory: the pairs' and walls' weights at initialization (1: the memory starts whole)
    support_memory_lags: int = 1  # support_memory: how many of the newest a - g it reads, as their mean (1 .. 4): a one-frame memory kept whole integrates the network's corrections and swings
    support_memory_clip: float = 1.5  # support_memory: the longest last a - g it reads, in g (0: no limit), so a landing's kick is not carried on
    support_memory_smooth: bool = False  # support_memory: each pair's share of the split weighted by a kernel of its distance at t-1 and t (graph.memory.pair_weight), so pairs entering and leaving the radius move the memory smoothly
    wall_barrier: bool = False  # wall_force normal / coulomb: a particle inside a wall's solid is pushed out by a learned stiffness (starting at 1 / frame^2) times its depth
    bounded_drag: bool = False  # wall_force "normal": drag coefficients in (0, 1) on the raw relative motion, so a wall can stop a particle's motion relative to it but never reverse it
    head_feature: bool = False  # the liquid above each particle (in layers, columns 1.5 spacings wide) as a liquid feature: the weight its pressure bears (needs gravity_given)
    density_feature: bool = False  # the kernel density of each particle's neighbourhood (compression) as a liquid feature
    loss: str = "mse"  # "mse" on normalized accelerations, or "huber" (quadratic below huber_delta, linear above: rare impacts weigh less)
    huber_delta: float = 1.0  # the Huber loss's switch point, in target standard deviations
    pushforward: int = 0  # at most this many learned steps (no gradient) unrolled before the loss step; 0: one-step training
    pushforward_after: int = 0  # gradient steps of one-step training before the unrolls begin
    noise: float = 0.0084  # input velocity noise std in particle spacings (paper: 0.00067 = 0.0056 r_l with its r_l = 0.12)
    noise_correction: float = 0.0  # share of the input position noise the target removes (0: GNS, velocity noise only; 1: back to the true position)
    drift: float = 0.0  # std of one velocity offset per window for the whole liquid, in spacings per frame, that the target removes
    drift_correction: float = 1.0  # share of the drift's offset (or with drift_walls of its part into the walls) that the target removes, so a rollout's offsets decay as (1 - c)^t per frame; 1: removed in one frame
    drift_walls: bool = False  # the drift's target removes only the offset's part into the nearest wall within r_object (tapering to 0 at r_object's edge) and keeps the rest, as the ground truth stops only motion into walls: sliding along a wall and a pour's outflow are not undone (data.windows.drift_kept)
    compression: float = 0.0  # the largest squeeze of a window's liquid columns toward their bottoms, in spacings per layer below (one draw per window; the target still lands on the truth), so the model learns to push a sagging column back up
    wall_intrusion: float = 0.0  # the deepest shift, in spacings, of a window's liquid towards its nearest wall within r_object (tapering to 0 at r_object's edge; one draw per window; the target still lands on the truth), so the model learns to push a liquid that sags into a wall back out
    intrusion_ramp: int = 0  # wall_intrusion built up over the last this many input frames (frame t-j shifted by max(0, 1 - j / R) of it), so a particle moves into the wall within the history and its path shows the face it entered through (wall_entry); 0: the same shift in every frame
    wall_entry: bool = False  # a particle inside a mesh's solid whose nearest face looks away from the face its path entered through (within the history) meets the wall at that face: a wall thinner than a particle's excursion (the jug's side wall is 3.5 mm) otherwise shows a particle past its middle the way out on the far side (needs signed_walls)
    restore_pole: float | None = None  # every input perturbation (noise, drift, compression, wall_intrusion) answered by a target that removes K E_t + D (E_t - E_{t-1}) of the last two frames' errors, K = (1 - p)^2, D = 1 - p^2, so a rollout's errors decay as p^t (data.windows.noisy_inputs); None: each perturbation's own target (noise_correction 1 is p = 0, one-frame return, unstable once the network over-answers by a third); needs noise_correction 1
    lag_offset: float = 0.0  # std (in g, per axis) of one acceleration offset per window added to the whole liquid's acceleration history, last position and velocity kept, target unchanged: a remembered support that nothing explains is not to be kept
    batch_size: int = 2  # windows (graphs) per gradient step (paper: 20)
    steps: int = 2000  # gradient steps (paper: 2M)
    lr_init: float = 1.0e-4  # learning rate at step 0
    lr_final: float = 1.0e-6  # learning rate at the last step (exponential decay between)
    ema: float = 0.0  # decay per step of an exponential moving average of the weights, which checkpoints hand to rollouts, validation and warm starts (the trained weights are kept for --resume); 0: off, the last step's weights; 0.995 averages over about the last 200 steps, so what a checkpoint does depends less on its last few batches
    stats_samples: int = 100  # windows used for normalization statistics
    seed: int = 0  # sampling, noise and initialization seed
    log_every: int = 20  # steps between TensorBoard scalars
    checkpoint_every: int = 200  # steps between checkpoints
    valid_every: int = 500  # steps between validations (0: never)
    valid_windows: int = 20  # windows in the one-step validation error
    valid_rollout_frames: int = 40  # frames of the validation rollout
    select_data: tuple[str, ...] = ()  # held-out episode files of the checkpoint selection: every select_every steps the raw network rolls out over their first episodes, and the weights closest to the truth are kept as OUT/best.pt (training.selection)
    select_every: int = 0  # steps between selection screens (0: off; needs select_data)
    select_episodes: int = 2  # episodes screened per select_data file (the first ones)
    select_frames: int = 200  # frames rolled out per screened episode (the pour's onset and main flow)
    init_from: str | None = None  # a checkpoint whose weights and normalizers start a new run (tensors of the same name and shape; the rest start fresh, the optimizer and step count at 0)
    max_episodes: int | None = None  # cap on training episodes loaded (None: all)
    device: str = "cpu"  # torch device; under torchrun each rank takes cuda:LOCAL_RANK when this is "cuda"

    def __post_init__(self):
        """Range checks: a value that cannot be honoured is an error, never quietly replaced."""
        problems = []

        def need(ok: bool, text: str):
            if not ok:
                problems.append(text)

        def number(name: str, low: float, strict: bool = True, high: float | None = None):
            v = getattr(self, name)
            ok = math.isfinite(v) and (v > low if strict else v >= low) and (high is None or v <= high)
            span = f"{'>' if strict else '>='} {low:g}" + (f" and <= {high:g}" if high is not None else "")
            need(ok, f"{name} must be a finite number {span}, got {v}")

        need(len(self.train) > 0, "train must list at least one episode file")
        for name in ("latent", "processor_steps", "mlp_layers", "batch_size", "steps", "stats_samples", "log_every",
                     "checkpoint_every", "valid_windows"):
            need(getattr(self, name) >= 1, f"{name} must be at least 1, got {getattr(self, name)}")
        for name in ("pushforward", "pushforward_after", "valid_every", "select_every"):
            need(getattr(self, name) >= 0, f"{name} must be at least 0, got {getattr(self, name)}")
        need(self.valid_rollout_frames >= _MIN_ROLLOUT_FRAMES,
             f"valid_rollout_frames must be at least {_MIN_ROLLOUT_FRAMES} (the model's history and one predicted "
             f"frame), got {self.valid_rollout_frames}")
        need(not self.pairwise or self.invariant_features,
             "pairwise decodes along the invariant relative velocities; set invariant_features: true")
        need(not self.pairwise or self.gravity_given,
             "pairwise forces cancel within the liquid, so gravity must be given; set gravity_given: true")
        need(not self.head_feature or self.gravity_given,
             "head_feature measures along the given gravity; set gravity_given: true")
        need(not self.head_scaled or (self.pairwise and self.head_feature),
             "head_scaled scales the pairwise forces by the head feature; set pairwise: true and head_feature: true")
        need(not self.acceleration_skip or (self.invariant_features and self.acceleration_lags != 0),
             "acceleration_skip reads the acceleration lags of the invariant features; set invariant_features: true "
             "and leave acceleration_lags above 0")
        need(not self.acceleration_skip_init or self.acceleration_skip,
             "acceleration_skip_init sets the weights of acceleration_skip; set acceleration_skip: true")
        need(not self.acceleration_skip_clip or (self.acceleration_skip and self.gravity_given),
             "acceleration_skip_clip limits the lags of acceleration_skip, in units of the given gravity; set "
             "acceleration_skip: true and gravity_given: true")
        need(not self.acceleration_skip_gate or self.acceleration_skip,
             "acceleration_skip_gate gates acceleration_skip; set acceleration_skip: true")
        need(not self.acceleration_skip_smooth or self.acceleration_skip,
             "acceleration_skip_smooth smooths the lags of acceleration_skip; set acceleration_skip: true")
        need(not self.support_memory or (self.invariant_features and self.gravity_given),
             "support_memory splits the last a - g of the invariant features; set invariant_features: true and gravity_given: true")
        need(not self.support_memory_smooth or self.support_memory, "support_memory_smooth weights the support memory's pairs; set support_memory: true")
        need(1 <= self.support_memory_lags <= _MAX_LAGS,
             f"support_memory_lags must lie in 1 .. {_MAX_LAGS} (the model's history), got {self.support_memory_lags}")
        need(not self.wall_barrier or self.wall_force in ("normal", "coulomb"),
             "wall_barrier pushes along the normal of normal walls; set wall_force: normal or coulomb")
        need(not self.lag_offset or self.gravity_given, "lag_offset is given in units of gravity; set gravity_given: true")
        need(not self.bounded_drag or self.wall_force in ("normal", "coulomb"),
             "bounded_drag bounds the drag of normal walls; set wall_force: normal or coulomb")
        need(self.wall_force in ("free", "normal", "coulomb"),
             f"wall_force must be 'free', 'normal' or 'coulomb', got {self.wall_force!r}")
        need(self.wall_force == "free" or (self.pairwise and self.signed_walls),
             "wall_force 'normal' shapes the wall forces of pairwise decoding and reads the signed distance; set "
             "pairwise: true and signed_walls: true")
        need(self.acceleration_lags is None or 0 <= self.acceleration_lags <= _MAX_LAGS,
             f"acceleration_lags must lie in 0 .. {_MAX_LAGS} (the model's history), got {self.acceleration_lags}")
        need(self.acceleration_lags is None or self.invariant_features,
             "acceleration_lags applies to invariant_features (the liquid features are then accelerations); set invariant_features: true")
        need(not self.select_every or len(self.select_data) > 0,
             "select_every screens the episodes of select_data; list at least one episode file there (or set select_every: 0)")
        need(self.select_episodes >= 1, f"select_episodes must be at least 1, got {self.select_episodes}")
        need(self.select_frames >= _MIN_ROLLOUT_FRAMES,
             f"select_frames must be at least {_MIN_ROLLOUT_FRAMES} (the model's history and one predicted frame), "
             f"got {self.select_frames}")
        need(self.max_episodes is None or self.max_episodes >= 1, f"max_episodes must be at least 1, got {self.max_episodes}")
        for name in ("r_liquid", "r_object", "huber_delta", "lr_init", "lr_final"):
            number(name, 0.0)
        for name in ("noise", "drift", "acceleration_skip_clip", "lag_offset", "support_memory_clip"):
            number(name, 0.0, strict=False)
        number("noise_correction", 0.0, strict=False, high=1.0)
        number("drift_correction", 0.0, strict=False, high=1.0)
        need(math.isfinite(self.ema) and 0.0 <= self.ema < 1.0, f"ema must lie in [0, 1) (0: off), got {self.ema}")
        number("compression", 0.0, strict=False, high=0.5)
        number("wall_intrusion", 0.0, strict=False, high=2.0)
        need(self.restore_pole is None or (math.isfinite(self.restore_pole) and 0.0 <= self.restore_pole < 1.0),
             f"restore_pole must lie in [0, 1), got {self.restore_pole}")
        need(self.restore_pole is None or self.noise_correction == 1.0,
             "restore_pole sets how the noise is corrected; set noise_correction: 1")
        need(not self.drift_walls or self.drift > 0, "drift_walls shapes the drift's target; set drift above 0")
        need(self.intrusion_ramp >= 0, f"intrusion_ramp must be at least 0, got {self.intrusion_ramp}")
        need(not self.intrusion_ramp or self.wall_intrusion > 0, "intrusion_ramp builds up wall_intrusion; set wall_intrusion above 0")
        need(not self.wall_entry or self.signed_walls, "wall_entry moves the signed walls' points; set signed_walls: true")
        need(self.loss in ("mse", "huber"), f"loss must be 'mse' or 'huber', got {self.loss!r}")
        if problems:
            # from_dict turns this into a ConfigError that names the config file.
            raise ValueError("; ".join(problems))
