# Recipe ablation, row "memory4-entry" (round 14): "memory4-pole-ema" with the walls met at the face a particle
# entered through (wall_entry), intruded windows that move into the wall over the last two frames (intrusion_ramp 2)
# and reach 1.0 spacings instead of 0.8: 96-97 % of the liquid a slowly tilting jug loses passes through the
# jug's 3.5 mm solid (results/recipe/README.md, round 14).
#   fluidmanip train --config configs/recipe/memory4-entry.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/memory4-entry
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 1500
lr_init: 1.5e-4
lr_final: 5.0e-6
stats_samples: 200
checkpoint_every: 250
valid_every: 0
valid_windows: 20
valid_rollout_frames: 60
invariant_features: true
gravity_given: true
contact_growth: true
density_feature: true
head_feature: true
head_scaled: true
pushforward: 0
pushforward_after: 0
signed_walls: true
noise: 0.05
noise_correction: 1.0
linear_skip: false
pairwise: true
wall_force: normal
drift: 0.1
bounded_drag: true
floor_catch: true
acceleration_lags: 0
support_memory: true
support_memory_init: 1.0
support_memory_lags: 4
support_memory_clip: 1.5
init_from: results/recipe/checkpoints/memory4-smooth.pt
wall_barrier: true
wall_intrusion: 1.0
support_memory_smooth: true
restore_pole: 0.5
seed: 1
ema: 0.995
wall_entry: true
intrusion_ramp: 2
