# Recipe ablation, row "drift": the "skip" row plus one random velocity offset per training window for the whole
# liquid (std 0.1 spacings per frame = 0.6 mm / frame), removed by the target. In the earlier rows' raw rollouts the
# liquid lags behind its accelerating container by about 1 mm / frame within 15 frames, far beyond the velocity
# errors that per-particle noise shows them (0.13 mm / frame); with invariant features only the walls reveal such
# an offset, so the model must learn to make a liquid in contact co-move with its walls.
#   fluidmanip train --config configs/recipe/drift.yaml
# Data: the 90 training episodes and the 4 validation episodes of configs/demo.yaml.
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/drift
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 4000
lr_init: 5.0e-4
lr_final: 1.0e-5
stats_samples: 200
checkpoint_every: 250
valid_every: 1000
valid_windows: 20
valid_rollout_frames: 60
invariant_features: true
gravity_given: true
contact_growth: true
density_feature: true
pushforward: 3
pushforward_after: 600
signed_walls: true
noise: 0.05
noise_correction: 1.0
linear_skip: true
drift: 0.1
