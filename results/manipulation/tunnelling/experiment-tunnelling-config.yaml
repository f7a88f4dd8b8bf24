which: tunnelling
project_crossings: false
checkpoints: demo=fluidmanip/assets/demo_model.pt,full=results/small/checkpoints/full.pt,gns=results/small/checkpoints/gns.pt
out: results/manipulation/tunnelling
episodes: 1
frames: 120
speeds:
- 1.0
- 2.0
- 4.0
- 8.0
