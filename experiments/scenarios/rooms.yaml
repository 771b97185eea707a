name: rooms
workspace:
  x: [-3.0, 3.0]
  y: [-2.5, 2.5]
robot:
  start: [-2.3, 1.238, 0.0, 0.0, 0.0, 0.0, 0.0]
walls:
- start: [-1.0, -2.8]
  end: [-1.0, 2.8]
  height: 2.0
  thickness: 0.15
  opening: {kind: rect, offset: 0.411, width: 0.75, height: 1.6}
- start: [1.0, -2.8]
  end: [1.0, 2.8]
  height: 2.0
  thickness: 0.15
  opening: {kind: arch, offset: -0.691, width: 0.8, height: 1.45}
- start: [1.0, 0.0]
  end: [3.2, 0.0]
  height: 2.0
  thickness: 0.15
  opening: {kind: arch, offset: -0.459, width: 0.8, height: 1.45}
obstacles: []
missions:
- human: [2.4, 1.688, 3.141592653589793]
  tolerance: 0.03
seed: 0
