# Small protocol (docs/protocols.md), one config for all five models:
#   fluidmanip train --config configs/small.yaml --set model=M --set out=runs/small/M
#   for M in full, ablated, gns, mgn, mgn_star. Data: the 90 training episodes of configs/demo.yaml.
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/small/full
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 1200
lr_init: 5.0e-4
lr_final: 1.0e-5
stats_samples: 100
checkpoint_every: 200
valid_every: 600
valid_windows: 10
valid_rollout_frames: 20
