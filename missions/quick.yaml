# yaml-language-server: $schema=../docs/schema/mission.schema.json
#
# A small mission for tests and first tries: one base location and a shallow cut —
# a gentle 10 deg rise in front of the machine, cut down to level ground over a
# 2 m x 2 m ROI (about 1.4 m^3 of soil, one or two bucket loads), then an inspection
# with the boom camera (multi-view stereo over a 60 deg swing).
name: quick
description: one base location, shallow cut to level ground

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

dump_site: {x: 4.0, y: -4.6, radius: 2.3, release_height: 1.5}   # the pile stays in this disc, at most 1.0 m high

inspection:
  swing_range: 60      # deg, swing-only sweep centred on the ROI
  boom_angle: 30       # deg: the camera's optical axis meets the ground 6.2 m out, the ROI's middle
  stereo_pairs: 12

plugins:
  mapping: kalman_grid
  planning: dfs_astar
  mpc: osqp
  inspection: mvs_two_step

backend: {kind: sim}

executive:
  tick_rate_hz: 10
  max_duration_s: 900
  max_dig_cycles: 20
