# The quick mission moved 16 m forward, with the mapper's old 40 m default written out:
# the ROI (x 22..24 m) lies outside the map's x_range, so the map would never see it.
name: broken
machine: hx300
site:
  area: {x: [10, 34], y: [-7, 7]}
  cell: 0.1
  ground: {kind: slope, angle: 10, toe: 21.0, height: 1.0}
target: {kind: plane, height: 0.0}
roi: {kind: rectangle, centre: [23.0, 0.0], depth: 2.0, width: 2.0}
tolerances:
  tip_grading_threshold: 0.30
  final: 0.10
base_locations:
  - {x: 16.0, y: 0.0}
dump_site: {x: 18.0, y: -5.0, release_height: 1.5}
plugins:
  mapping:
    name: kalman_grid
    config: {x_range: [-20, 20], y_range: [-20, 20]}
  planning: dfs_astar
  mpc: osqp
backend: {kind: sim}
# expect: map_extent_misses_roi.yaml:20:23: plugins.mapping.config.x_range: the map's extent [-20, 20] does not cover the ROI (x 22 to 24 m); leave x_range out to map the site area (x 10 to 34 m)
