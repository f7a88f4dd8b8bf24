# Recipe ablation, row "physics": Galilean-invariant features, gravity given to the integrator, a contact band
# that grows with displacement; otherwise the "paper" row.
#   fluidmanip train --config configs/recipe/physics.yaml
# Data: the 90 training episodes and the 4 validation episodes of configs/demo.yaml.
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/physics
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
