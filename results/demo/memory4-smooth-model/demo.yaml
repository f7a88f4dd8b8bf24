# The shipped demo model (fluidmanip/assets/demo_model.pt): the training recipe of results/recipe/README.md, row
# "memory4-smooth" (round 12): pair forces, normal walls with a barrier, the support memory with its pairs weighted
# by their kernel, windows whose liquid is shifted into its walls. Small enough to train on a 2-core CPU. It is
# shipped raw: no crossing projection (graph.crossing_offset 0), graph.floor_catch on.
# Data:
#   fluidmanip generate --scene rotation    --episodes 30 --seed 1 --out data/rotation-train.h5    --workers 2
#   fluidmanip generate --scene translation --episodes 30 --seed 1 --out data/translation-train.h5 --workers 2
#   fluidmanip generate --scene fullbody    --episodes 30 --seed 1 --out data/fullbody-train.h5    --workers 2
#   fluidmanip generate --scene rotation    --episodes 4  --seed 2 --out data/rotation-test.h5     --workers 2
# Training: a chain of five runs, 11 500 steps in all, each but the first starting from the one before (init_from)
# with its own learning-rate restart; two runs side by side take about 1 s a step each here (1500 steps: 25 min),
# one alone about 0.5 s. From scratch:
#   fluidmanip train --config configs/recipe/memory4-nolags.yaml          # 2500 steps, cold start
#   fluidmanip train --config configs/recipe/memory4-intrusion.yaml       # +1500 (wall intrusion 0.8 spacings, barrier)
#   fluidmanip train --config configs/recipe/memory4-intrusion-long.yaml  # +3000
#   fluidmanip train --config configs/recipe/memory4-intrusion-long2.yaml # +3000
#   fluidmanip train --config configs/demo.yaml                           # +1500 with support_memory_smooth
# Each init_from names the committed checkpoint of the run before (results/recipe/checkpoints/); to chain your own
# runs, point it at runs/recipe/NAME/checkpoint.pt instead. This file is the last run ("memory4-smooth").
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/demo
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 1500
lr_init: 1.5e-4
lr_final: 5.0e-6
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
init_from: results/recipe/checkpoints/memory4-intrusion-long2.pt
wall_barrier: true
wall_intrusion: 0.8
support_memory_smooth: true
