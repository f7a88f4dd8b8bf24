# Recipe ablation, row "floor-safe": the "acc-skip-init" row with two bounds against the ringing that carried its
# poured liquid through the floor (round 9): the acceleration lags are read at most one and a half g long, so a
# landing's kick is not carried on, and the walls' drag takes away at most a particle's motion relative to them.
# The floor keeps an edge to a particle below it (floor_catch), in training as in rollouts.
#   fluidmanip train --config configs/recipe/floor-safe.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/floor-safe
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
wall_force: normal
drift: 0.1
acceleration_skip_init: 1.0
acceleration_skip_clip: 1.5
bounded_drag: true
floor_catch: true
