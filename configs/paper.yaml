# The paper's protocol (appendix "Architecture and training"): 10 x 128 processor, batch 20,
# 2M steps, Adam with the learning rate decaying from 1e-4 to 1e-6. On a GPU:
#   fluidmanip generate --scene rotation --episodes 400 --seed 1 --out data/paper/rotation-train.h5 --device cuda
#   (likewise translation and fullbody: 1200 training episodes in all; 120 test episodes with --seed 2)
#   fluidmanip train --config configs/paper.yaml [--nproc-per-node 4]
train: [data/paper/rotation-train.h5, data/paper/translation-train.h5, data/paper/fullbody-train.h5]
valid: data/paper/rotation-test.h5
out: runs/paper-full
model: full
latent: 128
processor_steps: 10
mlp_layers: 2
batch_size: 20
steps: 2000000
lr_init: 1.0e-4
lr_final: 1.0e-6
stats_samples: 1000
checkpoint_every: 10000
valid_every: 20000
device: cuda
