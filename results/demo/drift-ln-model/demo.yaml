# The shipped demo model (fluidmanip/assets/demo_model.pt): the training recipe of results/recipe/README.md
# (row "drift" plus floor_catch and noise 0.02 spacings), small enough to train on a 2-core CPU. It is shipped raw:
# no crossing projection (graph.crossing_offset 0).
# Data:
#   fluidmanip generate --scene rotation    --episodes 30 --seed 1 --out data/rotation-train.h5    --workers 2
#   fluidmanip generate --scene translation --episodes 30 --seed 1 --out data/translation-train.h5 --workers 2
#   fluidmanip generate --scene fullbody    --episodes 30 --seed 1 --out data/fullbody-train.h5    --workers 2
#   fluidmanip generate --scene rotation    --episodes 4  --seed 2 --out data/rotation-test.h5     --workers 2
# Training, one run (about 1 step/s here, so 24 000 steps take about 7 hours; continue a stopped run with --resume):
#   fluidmanip train --config configs/demo.yaml
# The shipped weights (20 250 steps) came from a chain of resumed runs of configs/recipe/drift.yaml, whose schedule
# was lengthened on the way (results/recipe/README.md, rounds 2 to 5):
#   4000 steps (steps=4000) -> 9500 (steps 12000, cut to 9500 at step 5000) -> 16 000 (steps=16000)
#   -> 18 500 (steps=24000) -> 20 250 (steps=24000, floor_catch=true, noise=0.02; checkpoint drift-ln-20250.pt).
# A single run of this file follows the same recipe with one schedule; it has not been run to its end.
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/demo
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 24000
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
floor_catch: true
noise: 0.02
noise_correction: 1.0
linear_skip: true
drift: 0.1
