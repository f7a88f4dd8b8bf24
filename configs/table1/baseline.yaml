# Table 1 (results/small/), the node-based baselines GNS, MGN and MGN*: the training options of the shipped model's
# recipe that are not part of the Full model's network or graph (gravity given to the integrator, position noise
# of 0.05 spacings removed by the target, a per-window velocity drift, windows shifted into their walls), the same
# size and the same budget as configs/table1/full.yaml: 4000 steps of batch 2 (8000 windows). Measured here: GNS about
# 2 s a step with the 2 cores shared by four to five jobs.
#   fluidmanip train --config configs/table1/baseline.yaml --set model=gns      --set out=runs/table1/gns
#   fluidmanip train --config configs/table1/baseline.yaml --set model=mgn      --set out=runs/table1/mgn
#   fluidmanip train --config configs/table1/baseline.yaml --set model=mgn_star --set out=runs/table1/mgn_star
train: [data/rotation-train.h5, data/translation-train.h5, data/fullbody-train.h5]
valid: data/rotation-test.h5
out: runs/table1/gns
model: gns
latent: 48
processor_steps: 4
mlp_layers: 2
batch_size: 2
steps: 4000
lr_init: 5.0e-4
lr_final: 1.0e-5
stats_samples: 200
checkpoint_every: 250
valid_every: 0
valid_windows: 20
valid_rollout_frames: 60
gravity_given: true
noise: 0.05
noise_correction: 1.0
drift: 0.1
wall_intrusion: 0.8
