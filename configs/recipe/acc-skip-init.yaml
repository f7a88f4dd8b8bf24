# Recipe ablation, row "acc-skip-init": the "acc-skip" row (normal walls, head-scaled pushes, acceleration lags)
# with the lag weights starting at a sum of 1 (acceleration_skip_init), a quarter per lag. Normal walls cannot
# hold liquid still on a slope, so the lags, not the walls, must carry the weight when the jug turns; started at 0
# the weights had reached a sum of 0.63 by step 1000 and the liquid left through the jug's bottom.
#   fluidmanip train --config configs/recipe/acc-skip-init.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/acc-skip-init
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
