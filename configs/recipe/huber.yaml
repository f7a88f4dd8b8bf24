# Recipe ablation, row "huber": the "denoise" row with the Huber loss (delta = 1 target std). A pour's accelerations are
# heavy-tailed: 1 % of the particle-frames (impacts on walls and the floor) hold 88 % of the vertical variance, so
# under the squared error they decide the gradient and the support of the resting liquid is left imprecise.
# The "denoise" row is: the "pushforward" row plus the signed wall distance on liquid-object edges, input
# noise six times larger (0.05 spacings = 0.3 mm, near the data's 90th-percentile per-frame acceleration of 0.5 mm),
# and targets that remove the input position noise too (noise_correction: 1): the network learns to push a particle
# that has come too close to a wall or to its neighbours back to where the data keep it.
#   fluidmanip train --config configs/recipe/huber.yaml
# Data: the 90 training episodes and the 4 validation episodes of configs/demo.yaml.
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/recipe/huber
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 5000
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
loss: huber
huber_delta: 1.0
