name: broken
machine: hx300
site:
  area: {x: [-6, 12], y: [-7, 7]}
  cell: 0.1
  ground: {kind: slope, angle: 10, toe: 5.0, height: 1.0}
target: {kind: plane, height: 0.0}
roi: {kind: rectangle, centre: [7.0, 0.0], depth: 2.0, width: 2.0}
tolerances:
  tip_grading_threshold: 0.30
  final: 0.10
base_locations:
  - {x: 0.0, y: 0.0}
dump_site: {x: 2.0, y: -5.0, release_height: 1.5}
plugins:
  mapping: kalman_grid
  planning: dfs_astar
  mpc: ipopt
backend: {kind: sim}
# expect: unknown_plugin_no_match.yaml:18:8: plugins.mpc: unknown mpc plugin 'ipopt'; installed: cvxpy, ilqr_al, osqp, unconstrained
