# Recipe ablation, row "normal-walls": the "pairwise" row whose walls push only along their normal and drag only
# against relative sliding (wall_force: normal), warm-started from the pairwise-long checkpoint at step 5500 and
# trained on the rest of its schedule (the learning rate it had there, decaying at the same rate), so that it is
# compared step for step with pairwise-long continued. With free wall vectors the contact band (2.4 spacings)
# covers 78 % of a jug's liquid, and the walls carry its weight directly: teacher-forced on a held-out pour,
# particles within the band get 110-118 % of the support against gravity and the rest 23 % (diagnosis in
# results/recipe/README.md, round 7), which holds the liquid in a tilted jug.
#   fluidmanip train --config configs/recipe/normal-walls.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/normal-walls
init_from: results/recipe/checkpoints/pairwise-long-5500.pt
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 10500
lr_init: 1.303e-4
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
pushforward: 3
pushforward_after: 0
signed_walls: true
noise: 0.05
noise_correction: 1.0
linear_skip: false
pairwise: true
wall_force: normal
drift: 0.1
