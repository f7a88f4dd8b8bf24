# Recipe ablation, row "pairwise-acc-skip-init": the "pairwise-acc-skip" row with the lag weights starting at a
# sum of 1 (acceleration_skip_init), a quarter per lag. Started at 0, the weights summed to 0.37 after 1000 steps
# (0.63 with normal walls), and a particle at rest needs a sum near 1 to keep its support from its own
# history. Same schedule as "pairwise-acc-skip" (2500 steps).
#   fluidmanip train --config configs/recipe/pairwise-acc-skip-init.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/pairwise-acc-skip-init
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
acceleration_skip: true
pushforward: 3
pushforward_after: 600
signed_walls: true
noise: 0.05
noise_correction: 1.0
linear_skip: true
pairwise: true
drift: 0.1
acceleration_skip_init: 1.0
