name: missions
workspace:
  x: [-3.0, 3.0]
  y: [-3.0, 3.0]
robot:
  start: [-2.3, 0.107, 0.0, 0.0, 0.0, 0.0, 0.0]
walls:
- start: [0.0, -3.3]
  end: [0.0, 3.3]
  height: 2.0
  thickness: 0.15
  opening: {kind: arch, offset: 0.411, width: 0.9, height: 1.5}
obstacles:
- name: crate
  shape: box
  size: [0.5, 0.5, 0.8]
  position: [-1.8, -0.905, 0.4]
  rpy: [0.0, 0.0, 0.0]
- name: cart
  shape: box
  size: [0.5, 0.5, 0.6]
  position: [1.3, 0.9398107176008175, 0.3]
  rpy: [0.0, 0.0, 0.0]
  motion:
    waypoints:
    - [0.0, 1.3, 0.94, 0.3]
    - [10.0, 1.3, -0.94, 0.3]
    - [20.0, 1.3, 0.94, 0.3]
missions:
- human: [2.5, -0.921, 3.141592653589793]
  tolerance: 0.03
- human: [-1.959, 2.6, -1.5707963267948966]
  tolerance: 0.03
- human: [1.017, -2.6, 1.5707963267948966]
  tolerance: 0.03
seed: 0
