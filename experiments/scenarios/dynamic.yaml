name: dynamic
workspace:
  x: [-3.0, 3.0]
  y: [-2.0, 2.0]
robot:
  start: [-2.4, 1.088, 0.0, 0.0, 0.0, 0.0, 0.0]
walls:
- start: [-0.1579, -2.6]
  end: [0.3223, 2.6]
  height: 2.0
  thickness: 0.2
  opening: {kind: arch, offset: -0.551, width: 0.9, height: 1.5}
obstacles:
- name: person
  shape: cylinder
  size: [0.22, 1.7]
  position: [1.054, 2.37, 0.85]
  rpy: [0.0, 0.0, 0.0]
  motion:
    waypoints:
    - [0.0, 1.054, 2.37, 0.85]
    - [6.262, 1.054, 2.37, 0.85]
    - [11.372, 0.502, -3.605, 0.85]
    announced: false
- name: cart
  shape: box
  size: [0.6, 0.5, 0.6]
  position: [-1.078, -2.8, 0.3]
  rpy: [0.0, 0.0, 0.0]
  motion:
    waypoints:
    - [0.0, -1.078, -2.8, 0.3]
    - [0.227, -1.078, -2.8, 0.3]
    - [3.074, -1.078, 0.047, 0.3]
    - [7.534, -1.078, 0.047, 0.3]
    - [10.286, -1.078, 2.8, 0.3]
    announced: false
missions:
- human: [2.4, 0.66, 3.141592653589793]
  tolerance: 0.03
- human: [2.003, 1.75, -1.5707963267948966]
  tolerance: 0.03
- human: [-2.5, -1.038, 0.0]
  tolerance: 0.03
seed: 0
