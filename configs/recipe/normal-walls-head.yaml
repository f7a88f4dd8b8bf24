# Recipe ablation, row "normal-walls-head": the "normal-walls" row with the head feature, the liquid above each
# particle in layers (graph.build.liquid_head). With walls that push only along their normal, the pair forces must
# carry the liquid's weight down to the jug's bottom, so each particle must know the pressure it bears: the head of
# liquid above it. Four message-passing steps of 1.8 spacings see about 7 spacings, a jug's whole depth, and the
# ground truth's resting liquid is not measurably denser at the bottom (kernel density std 7-8 % within a layer,
# no trend with depth), so the network cannot read the pressure off its neighbourhood. Warm-started like
# "normal-walls" (the liquid encoder's first layer, whose input grows by one, starts fresh).
#   fluidmanip train --config configs/recipe/normal-walls-head.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/normal-walls-head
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
head_feature: true
pushforward: 3
pushforward_after: 0
signed_walls: true
noise: 0.05
noise_correction: 1.0
linear_skip: false
pairwise: true
wall_force: normal
drift: 0.1
