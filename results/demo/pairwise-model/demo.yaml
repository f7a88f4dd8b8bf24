# The shipped demo model (fluidmanip/assets/demo_model.pt): the training recipe of results/recipe/README.md, row
# "pairwise" (pair forces, equal and opposite, plus wall forces), small enough to train on a 2-core CPU. It is
# shipped raw: no crossing projection (graph.crossing_offset 0), and graph.floor_catch set for rollouts.
# Data:
#   fluidmanip generate --scene rotation    --episodes 30 --seed 1 --out data/rotation-train.h5    --workers 2
#   fluidmanip generate --scene translation --episodes 30 --seed 1 --out data/translation-train.h5 --workers 2
#   fluidmanip generate --scene fullbody    --episodes 30 --seed 1 --out data/fullbody-train.h5    --workers 2
#   fluidmanip generate --scene rotation    --episodes 4  --seed 2 --out data/rotation-test.h5     --workers 2
# Training, one run (about 0.5 step/s here with another job on the second core, so 16 000 steps take about
# 9 hours; continue a stopped run with --resume):
#   fluidmanip train --config configs/demo.yaml
# The shipped weights (7000 steps) came from resumed runs of configs/recipe/pairwise.yaml (results/recipe/README.md,
# rounds 6 and 7): 4000 steps (steps=4000) -> 7000 (steps=16000; checkpoint results/recipe/checkpoints/pairwise-long.pt
# at step 7000, before it was trained on). The schedule was lengthened at step 4000, so the learning rate jumped
# from 1e-5 back to 1.9e-4 there; a single run of this file keeps one schedule and has not been run to its end.
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/demo
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 16000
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
linear_skip: true
pairwise: true
drift: 0.1
