# Recipe ablation, row "skip": the "denoise" row plus a linear skip from the normalized node and liquid-object edge
# features to the output (linear_skip). Raw rollouts of the earlier rows fail as the jug starts to move: the liquid
# lags behind its container and 8-9 % of it ends inside the jug's walls by frame 20. A particle that co-moves
# with a wall needs the wall's coming displacement relative to its own: a linear function of its edge feature.
#   fluidmanip train --config configs/recipe/skip.yaml
# Data: the 90 training episodes and the 4 validation episodes of configs/demo.yaml.
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/skip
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
