# yaml-language-server: $schema=../../../docs/schema/mission.schema.json
#
# level_patch.yaml, then inspected: the boom camera's multi-view stereo over a 30 deg swing
# with 6 stereo pairs (the quick mission takes 12 over 60 deg). The smoke benchmark's mission
# with an inspection figure.
name: level_patch_inspected
description: one base location, a small patch cut to level ground and inspected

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

inspection:
  swing_range: 30      # deg, swing-only sweep centred on the ROI
  boom_angle: 30       # deg
  stereo_pairs: 6

plugins:
  mapping: kalman_grid
  planning: dfs_astar
  mpc: osqp
  inspection: mvs_two_step

backend: {kind: sim}

executive:
  tick_rate_hz: 10
  max_duration_s: 300
  max_dig_cycles: 8
