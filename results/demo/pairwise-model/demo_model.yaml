# The shipped demo model: 7000 steps of the training recipe's pairwise row (configs/demo.yaml says how they were
# run), shipped raw: graph.crossing_offset = 0 (no crossing projection), graph.floor_catch = true (set for rollouts;
# the run trained without it, and ground-truth windows have the same graphs either way). Its resolved training
# config (the last run of the chain):
train:
- data/rotation-train.h5
- data/translation-train.h5
- data/fullbody-train.h5
valid: data/rotation-test.h5
out: runs/recipe/pairwise
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
pairwise: true
linear_skip: true
r_liquid: 1.8
r_object: 2.4
surface_velocity: false
invariant_features: true
contact_growth: true
gravity_given: true
signed_walls: true
floor_catch: false
acceleration_lags: null
density_feature: true
loss: mse
huber_delta: 1.0
pushforward: 3
pushforward_after: 600
noise: 0.05
noise_correction: 1.0
drift: 0.1
batch_size: 2
steps: 16000
lr_init: 0.0005
lr_final: 1.0e-05
stats_samples: 200
seed: 0
log_every: 20
checkpoint_every: 250
valid_every: 0
valid_windows: 20
valid_rollout_frames: 60
max_episodes: null
device: cpu
