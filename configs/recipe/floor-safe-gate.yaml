# Recipe ablation, row "floor-safe-gate": the "floor-safe" row with a per-particle gate on the acceleration skip
# (acceleration_skip_gate). In floor-safe's rollouts the lags held 90 % of the liquid's weight in the turning jug and
# kept holding it where no wall did, so the liquid stayed in the jug; the gate lets the network drop a particle's
# last support at once instead of cancelling it component by component.
#   fluidmanip train --config configs/recipe/floor-safe-gate.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/floor-safe-gate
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
acceleration_skip_clip: 1.5
bounded_drag: true
floor_catch: true
acceleration_skip_gate: true
