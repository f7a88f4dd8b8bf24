# Recipe ablation, row "smooth": the "floor-safe-gate" row with the skip reading each lag averaged over the
# particle's liquid neighbourhood (acceleration_skip_smooth). With lag weights summing to about 1, one frame's
# particle-scale error returns in every later frame: the liquid in a still jug spread to 10 neighbours of the
# data's 12 and climbed out within 80 frames (round 9).
#   fluidmanip train --config configs/recipe/smooth.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/smooth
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
acceleration_skip_smooth: true
