name: arch
workspace:
  x: [-3.0, 3.0]
  y: [-2.0, 2.0]
robot:
  start: [-2.4, -1.16, 0.0, 0.0, 0.0, 0.0, 0.0]
walls:
- start: [-0.3131, -2.6]
  end: [0.5322, 2.6]
  height: 2.0
  thickness: 0.2
  opening: {kind: arch, offset: -0.826, width: 0.9, height: 1.5}
obstacles: []
missions:
- human: [2.4, 0.752, 3.141592653589793]
  tolerance: 0.03
seed: 0
