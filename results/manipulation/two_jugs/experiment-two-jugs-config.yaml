which: two-jugs
project_crossings: false
checkpoints: full=fluidmanip/assets/demo_model.pt
out: /work/t15/manip/two_jugs
episodes: 2
frames: 150
speeds:
- 1.0
- 2.0
- 4.0
- 8.0
