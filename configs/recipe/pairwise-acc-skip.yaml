# Recipe ablation, row "pairwise-acc-skip": the "pairwise" row (free wall forces) plus acceleration_skip. With the
# free walls the pairwise network holds its liquid up through the walls (near-wall gain 1.1, interior 0.25), which
# also holds it in a tilted jug; here the particles' own last accelerations can carry the support at rest instead.
# A shorter schedule than "pairwise" (2500 steps; compare with it at the same step).
#   fluidmanip train --config configs/recipe/pairwise-acc-skip.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/pairwise-acc-skip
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
acceleration_skip: true
pushforward: 3
pushforward_after: 600
signed_walls: true
noise: 0.05
noise_correction: 1.0
linear_skip: true
pairwise: true
drift: 0.1
