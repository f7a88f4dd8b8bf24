which: cement-mixer
project_crossings: true
checkpoints: paper=runs/cement/paper/checkpoint.pt,ours=runs/cement/ours/checkpoint.pt
out: results/manipulation/cement_mixer
episodes: 2
frames: 150
speeds:
- 1.0
- 2.0
- 4.0
- 8.0
