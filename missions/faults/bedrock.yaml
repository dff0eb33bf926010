# yaml-language-server: $schema=../../docs/schema/mission.schema.json
#
# The quick mission over bedrock: the rock lies 0.35 m under the initial ground, so the
# uphill half of the ROI (x > 7 m, where the 10 deg rise stands more than 0.35 m above the
# target) cannot be cut to the target. The executive finds the rock where the bucket
# stalls on it (relief pressure held with the cutting edge still), raises the target over
# it, finishes what can be finished and reports the area left (report.json: hard_ground).
# Seed 0 (2026-12-17): success after 172 s of machine time, three stalls, all on the rock;
# 0.49 m^2 reported left (where the rock really stands above the target: 0.48 m^2); 3.1 cm
# mean |error| against what could be reached.
#
#   earthcut run missions/faults/bedrock.yaml
name: bedrock
description: the quick mission with bedrock 0.35 m under the initial ground

machine: hx300

site:
  area: {x: [-6, 12], y: [-7, 7]}
  cell: 0.1
  ground: {kind: slope, angle: 10, toe: 5.0, height: 1.0}

target: {kind: plane, height: 0.0}

roi: {kind: rectangle, centre: [7.0, 0.0], depth: 2.0, width: 1.2}   # a strip of the quick mission's ROI: a short rehearsal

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

backend: {kind: sim, bedrock_depth: 0.35}

executive:
  tick_rate_hz: 10
  max_duration_s: 900
  max_dig_cycles: 20
