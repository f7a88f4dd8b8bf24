# Recipe ablation, row "nolags": the "drift" row with acceleration_lags 0. A particle's own past accelerations
# are no longer liquid features; it sees its motion only relative to its neighbours (ll edges) and the walls (ol
# edges). An inductive bias to test, not a measured fix: the lone-drop probe (experiments.probes.lone_drop) finds
# that drift-long-16k keeps -0.06 of a kick to a lone drop, so a lone particle's history is not what throws
# liquid out of the jug (results/recipe/README.md, round 5).
#   fluidmanip train --config configs/recipe/nolags.yaml
# Data: the 90 training episodes and the 4 validation episodes of configs/demo.yaml.
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/nolags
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
acceleration_lags: 0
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
