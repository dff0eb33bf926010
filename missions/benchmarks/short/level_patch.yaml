# yaml-language-server: $schema=../../../docs/schema/mission.schema.json
#
# The smoke benchmark's shortest mission: the quick mission's 10 deg rise cut down to level
# ground over a 1.0 m x 1.2 m patch (about 0.4 m^3), no inspection. Two dig cycles, one of
# them tip grading: about a minute of machine time, 20-30 s of wall time.
name: level_patch
description: one base location, a small patch cut to level ground

machine: hx300

site:
  area: {x: [-6, 12], y: [-7, 7]}
  cell: 0.1
  ground: {kind: slope, angle: 10, toe: 5.0, height: 1.0}

target: {kind: plane, height: 0.0}

roi: {kind: rectangle, centre: [6.5, 0.0], depth: 1.0, width: 1.2}

tolerances:
  tip_grading_threshold: 0.30
  final: 0.10

base_locations:
  - {x: 0.0, y: 0.0}

dump_site: {x: 4.0, y: -4.6, radius: 2.3, release_height: 1.5}

plugins:
  mapping: kalman_grid
  planning: dfs_astar
  mpc: osqp

backend: {kind: sim}

executive:
  tick_rate_hz: 10
  max_duration_s: 300
  max_dig_cycles: 8
