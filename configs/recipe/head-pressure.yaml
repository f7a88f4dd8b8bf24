# Recipe ablation, row "head-pressure": the "pairwise" row with walls that push only along their normal
# ("normal-walls"), the head feature ("normal-walls-head") and pressure terms scaled by it (head_scaled), trained
# from scratch. Warm-started from the free-wall network, normal walls leaked half the liquid: their pushes stayed
# near one target standard deviation where a jug's bottom under 7 layers must push about 17. Here a pair's push
# and a wall's push are each a part plus a part per layer of head above the particle, the form of hydrostatic
# pressure, so that a coefficient of order one carries the column. Same schedule as "pairwise" (4000 steps).
#   fluidmanip train --config configs/recipe/head-pressure.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/head-pressure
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
valid_every: 0
valid_windows: 20
valid_rollout_frames: 60
invariant_features: true
gravity_given: true
contact_growth: true
density_feature: true
head_feature: true
head_scaled: true
pushforward: 3
pushforward_after: 600
signed_walls: true
noise: 0.05
noise_correction: 1.0
linear_skip: false
pairwise: true
wall_force: normal
drift: 0.1
