# Recipe ablation, row "lag-offset": the "floor-safe-onestep" row trained on windows whose acceleration history
# carries one offset of 0.3 g (std, per axis) that the target does not follow (lag_offset). floor-safe-onestep keeps
# a standing jug's liquid but holds it in the turned jug: its lags carry the last support on where nothing
# holds the liquid any more.
#   fluidmanip train --config configs/recipe/lag-offset.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/lag-offset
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
pushforward: 0
pushforward_after: 0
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
lag_offset: 0.3
