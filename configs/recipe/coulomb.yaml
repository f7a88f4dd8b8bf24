# Recipe ablation, row "coulomb": the "floor-safe" row with Coulomb walls (wall_force: coulomb): a tangential hold
# no longer than a learned friction coefficient times the wall's push, as the ground truth's wall friction is.
# Normal walls let the liquid slide out of a turning jug but not stand in a still one; free walls held it in both.
#   fluidmanip train --config configs/recipe/coulomb.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/coulomb
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 2500
lr_init: 5.0e-4
lr_final: 1.0e-5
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
acceleration_skip: true
pushforward: 3
pushforward_after: 600
signed_walls: true
noise: 0.05
noise_correction: 1.0
linear_skip: false
pairwise: true
wall_force: coulomb
drift: 0.1
acceleration_skip_init: 1.0
acceleration_skip_clip: 1.5
bounded_drag: true
floor_catch: true
