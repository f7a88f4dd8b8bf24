# Recipe ablation, row "pushforward": the "density" row trained with up to 3 unrolled learned steps (no gradient)
# before the loss step from step 600 on (pushforward, as LagrangeBench does).
#   fluidmanip train --config configs/recipe/pushforward.yaml
# Data: the 90 training episodes and the 4 validation episodes of configs/demo.yaml.
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/pushforward
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 3000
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
