# Cement mixer (the paper's failure case): the same Full model with the paper's liquid-object features
# and with the closest surface point's velocity added, trained on the spinning drum.
# Ground truth: no-slip drum wall (wall_friction .inf), XSPH viscosity 0.1, spin 4-10 rad/s (scenes/families.py).
# Data:
#   fluidmanip generate --scene cement_mixer --episodes 20 --seed 1 --out data/cement_mixer-train.h5 --workers 2
#   fluidmanip generate --scene cement_mixer --episodes 1 --seed 2 --out data/cement_mixer-test.h5
# Training:
#   fluidmanip train --config configs/cement.yaml --set surface_velocity=false --set out=runs/cement/paper
#   fluidmanip train --config configs/cement.yaml --set surface_velocity=true --set out=runs/cement/ours
train: [data/cement_mixer-train.h5]
valid: data/cement_mixer-test.h5
out: runs/cement/ours
model: full
surface_velocity: true
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 6000
lr_init: 5.0e-4
lr_final: 1.0e-5
stats_samples: 100
checkpoint_every: 1000
valid_every: 1000
valid_windows: 10
valid_rollout_frames: 20
