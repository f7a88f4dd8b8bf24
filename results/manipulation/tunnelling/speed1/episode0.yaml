name: rotation
objects:
- name: floor
  mesh: floor
  kinematic: false
  position:
  - 0.0
  - 0.0
  - 0.0
  rotation:
  - 0.0
  - 0.0
  - 0.0
  motion: null
  plane: true
  scale: 1.0
  thin_shell: null
- name: cup
  mesh: martini
  kinematic: false
  position:
  - 0.10307913328710594
  - -0.08211631055297233
  - 0.0
  rotation:
  - 0.0
  - 0.0
  - 0.0
  motion: null
  plane: false
  scale: 1.0
  thin_shell: null
- name: jug
  mesh: vase
  kinematic: true
  position:
  - 0.035498550285245414
  - -0.029448467326912753
  - 0.14766861158613562
  rotation:
  - 0.0
  - 0.0
  - 5.621173249414588
  motion:
    type: velocities
    angular:
    - - 0
      - - 0.0
        - 0.0
        - 0.0
    - - 16
      - - 1.1904923564087666
        - 1.5275766497602692
        - -0.5235591217000505
    - - 70
      - - 0.0
        - 0.0
        - 0.0
    pivot:
    - 0.04487697786647699
    - 0.0
    - 0.12030094379080593
    smoothing: 12
    noise: null
  plane: false
  scale: 1.0
  thin_shell: null
liquid:
- container: jug
  particles: 1000
  box: null
frames: 120
dt: 0.016666666666666666
settle_frames: 40
viscosity: null
wall_friction: null
info:
  family: rotation
  pour: true
  seed: 2
  episode: 1
