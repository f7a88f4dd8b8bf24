# Recipe ablation, row "pairwise": the "drift" row with the pairwise decoder. The liquid's accelerations are pair
# forces (equal and opposite, along each pair's offset and relative velocity) plus wall forces, as the ground
# truth's position corrections are. Without it a free-falling 3 x 3 x 3 block speeds up at 1.25 g and grows 7x
# (drift-long-16k, experiments.probes.free_fall), and clusters thrown from the jug keep accelerating upwards.
#   fluidmanip train --config configs/recipe/pairwise.yaml
# Data: the 90 training episodes and the 4 validation episodes of configs/demo.yaml.
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/pairwise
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
pairwise: true
drift: 0.1
