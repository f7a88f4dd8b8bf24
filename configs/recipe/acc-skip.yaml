# Recipe ablation, row "acc-skip": the "head-pressure" row plus acceleration_skip, one learned scalar per
# acceleration lag times that lag's a - g, added per particle. Teacher-forced on liquid at rest, the
# head-pressure network fell at 0.62 g after 2000 steps (walls and pairs 0.38 of the support), and fitted to rest
# frames alone it gained only 0.09 more in 300 steps: its pair forces must balance a disordered packing, a global
# problem that four message-passing steps cannot solve. The best linear fit of pair and wall profiles of distance
# and head reaches 0.62 of the support. A particle at rest already carries its support in its last accelerations;
# in free fall they are 0, so a falling block still falls at exactly g. Same schedule as "pairwise" (4000 steps).
#   fluidmanip train --config configs/recipe/acc-skip.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/acc-skip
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
