# Table 1 (results/small/), the Full and Ablated models: the shipped model's recipe (configs/demo.yaml: pair forces,
# normal walls with a barrier, the kernel-weighted support memory, windows shifted into their walls) trained from
# scratch in one run of 4000 steps of batch 2 (8000 windows), the same budget as every Table 1 model
# (configs/table1/baseline.yaml). Measured here: 1 h 36 min with the 2 cores shared by four to five jobs (1.2 s a step).
#   fluidmanip train --config configs/table1/full.yaml
#   fluidmanip train --config configs/table1/full.yaml --set model=ablated --set out=runs/table1/ablated
out: runs/table1/full
steps: 4000
lr_init: 5.0e-4
lr_final: 1.0e-5
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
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
pushforward: 0
pushforward_after: 0
signed_walls: true
noise: 0.05
noise_correction: 1.0
linear_skip: false
pairwise: true
wall_force: normal
drift: 0.1
bounded_drag: true
floor_catch: true
acceleration_lags: 0
support_memory: true
support_memory_init: 1.0
support_memory_lags: 4
support_memory_clip: 1.5
wall_barrier: true
wall_intrusion: 0.8
support_memory_smooth: true
