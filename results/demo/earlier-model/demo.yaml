# The shipped demo model (fluidmanip/assets/demo_model.pt): small enough to train on a 2-core CPU.
# Data:
#   fluidmanip generate --scene rotation    --episodes 30 --seed 1 --out data/rotation-train.h5    --workers 2
#   fluidmanip generate --scene translation --episodes 30 --seed 1 --out data/translation-train.h5 --workers 2
#   fluidmanip generate --scene fullbody    --episodes 30 --seed 1 --out data/fullbody-train.h5    --workers 2
#   fluidmanip generate --scene rotation    --episodes 4  --seed 2 --out data/rotation-test.h5     --workers 2
# Training:
#   fluidmanip train --config configs/demo.yaml
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/demo
model: full
latent: 64
processor_steps: 5
# Trained before the radius study below; the default is now 1.8 spacings.
r_liquid: 1.5
mlp_layers: 2
batch_size: 2
steps: 12000
# A short schedule learns faster from a higher start than the paper's 1e-4 -> 1e-6 over 2M steps.
lr_init: 5.0e-4
lr_final: 5.0e-6
stats_samples: 200
checkpoint_every: 250
valid_every: 1000
valid_windows: 20
valid_rollout_frames: 60
