# The shipped demo model (fluidmanip/assets/demo_model.pt): the Table 1 Full model (configs/table1/full.yaml: pair
# forces, normal walls with a barrier, the kernel-weighted support memory, windows shifted into their walls; 4000
# steps from scratch, results/small/checkpoints/full.pt) continued by a restart of the learning rate, 3e-4 decaying
# to 5e-6 over 8000 steps, stopped at +2000: 6000 steps in all (README, "The learned simulator"). The restart's gain
# depends on its seed and on the checkpoint (results/recipe/README.md, rounds 18-20), so several seeds are run and
# the checkpoint is chosen on the validation set (docs/protocols.md), never on test episodes. It is shipped raw: no
# crossing projection (graph.crossing_offset 0), graph.floor_catch on.
# Data: docs/protocols.md ("Data": training seed 1, validation seed 3).
# Training, then the choice:
#   fluidmanip train --config configs/table1/full.yaml                     # the base, or take the committed one
#   for s in 0 1 2 3; do
#     fluidmanip train --config configs/demo.yaml --set seed=$s --set out=runs/demo-s$s --stop-after 2000
#   done
#   # each run's OUT/selection.json screens it every 250 steps; ship the best.pt with the lowest "best" Chamfer
# The shipped model is seed 0's +2000 checkpoint (validation screen 12.8 mm over the five families; seeds 1-3 at
# best 13.5-15.6), without its optimizer state and random generators. Run again with this file, seed 0 takes
# another path (round 20: its best.pt, +2000, is not the shipped weights and screens 11.0 mm).
out: runs/demo
steps: 8000
lr_init: 0.0003
lr_final: 5.0e-06
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/valid/rotation-valid.h5
model: full
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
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
wall_barrier: true
wall_intrusion: 0.8
support_memory_smooth: true
init_from: results/small/checkpoints/full.pt
select_data: [data/valid/rotation-valid.h5, data/valid/wine_beaker-valid.h5, data/valid/fullbody-valid.h5, data/valid/martini_bottle-valid.h5,
  data/valid/translation-valid.h5]
select_every: 250
select_episodes: 2
select_frames: 200
