name: two_jugs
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
  - -0.02416704670416176
  - 0.08637003292449327
  - 0.0
  rotation:
  - 0.0
  - 0.0
  - 0.0
  motion: null
  plane: false
  scale: 1.0
  thin_shell: null
- name: jug_a
  mesh: vase
  kinematic: true
  position:
  - -0.017834021197186786
  - -0.0002758098559906552
  - 0.17557068268722448
  rotation:
  - 0.0
  - 0.0
  - 1.6437575180951982
  motion:
    type: velocities
    angular:
    - - 0
      - - 0.0
        - 0.0
        - 0.0
    - - 24
      - - -1.022753008218086
        - -0.07475397180670543
        - 0.0
    - - 132
      - - 0.0
        - 0.0
        - 0.0
    pivot:
    - 0.04487697786647699
    - 0.0
    - 0.12030094379080593
    smoothing: 12
  plane: false
  scale: 1.0
  thin_shell: null
- name: jug_b
  mesh: vase
  kinematic: true
  position:
  - -0.030500072211136736
  - 0.1730158757049772
  - 0.18471310375969627
  rotation:
  - 0.0
  - 0.0
  - -1.4978351354945951
  motion:
    type: velocities
    angular:
    - - 0
      - - 0.0
        - 0.0
        - 0.0
    - - 14
      - - 1.4707953248850028
        - 0.10750180284626745
        - -0.0
    - - 92
      - - 0.0
        - 0.0
        - 0.0
    - - 203
      - - -0.9203296164754822
        - -0.06726775052243508
        - 0.0
    - - 327
      - - 0.0
        - 0.0
        - 0.0
    pivot:
    - 0.04487697786647699
    - 0.0
    - 0.12030094379080593
    smoothing: 12
  plane: false
  scale: 1.0
  thin_shell: null
liquid:
- container: jug_a
  particles: 1000
  box: null
- container: jug_b
  particles: 1000
  box: null
frames: 150
dt: 0.016666666666666666
settle_frames: 40
viscosity: null
wall_friction: null
info:
  family: two_jugs
  seed: 2
  episode: 0
