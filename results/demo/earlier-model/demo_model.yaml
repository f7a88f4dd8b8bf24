# The shipped demo model: 10500 steps of `fluidmanip train --config configs/demo.yaml`
# (configs/demo.yaml lists the data-generation commands), shipped with graph.crossing_offset = 0.003 m
# (the crossing projection after every step). Its resolved training config:
train:
- data/rotation-train.h5
- data/translation-train.h5
- data/fullbody-train.h5
valid: data/rotation-test.h5
out: runs/demo
model: full
latent: 64
processor_steps: 5
mlp_layers: 2
r_liquid: 1.5
r_object: 2.4
surface_velocity: false
noise: 0.0084
batch_size: 2
steps: 12000
lr_init: 0.0005
lr_final: 5.0e-06
stats_samples: 200
seed: 0
log_every: 20
checkpoint_every: 250
valid_every: 1000
valid_windows: 20
valid_rollout_frames: 60
max_episodes: null
device: cpu
