name: broken
machine: hx300
site:
  area: {x: [-6, 14], y: [-7, 7]}
  cell: 0.1
  ground: {kind: slope, angle: 40, toe: 3.8, height: 2.4}
target: {kind: slope, angle: 45, toe: 4.6, height: 1.5}
roi: {kind: rectangle, centre: [5.6, 0.0], depth: 3.0, width: 2.0}
tolerances:
  tip_grading_threshold: 0.50
  final: 0.10
base_locations:
  - {x: 0.0, y: 0.0}
dump_site: {x: -3.0, y: -4.0, radius: 1.0, release_height: 1.5}
plugins:
  mapping: kalman_grid
  planning: dfs_astar
  mpc: osqp
backend: {kind: sim}
# expect: face_not_finishable.yaml:13:3: base_locations: 8 % of the ROI (x 4.7 to 4.7 m, y -0.9 to 0.9 m, where the target is 0.12 to 0.12 m high) cannot be finished from any base location
