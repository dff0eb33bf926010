# yaml-language-server: $schema=../../docs/schema/mission.schema.json
#
# Paper Fig. 9 (b), slope with a crater: the smooth 30 deg face of slope30.yaml, 1 m high, with a
# bowl-shaped crater 0.7 m in radius and 0.25 m deep in it (the paper's second inspection scenario,
# as in backends/sim/inspection_scene.py), cut from the same 40 deg bank. The crater is part of the
# target: the machine has to dig the bowl into the face.
#
# One base location; the crater's centre is 0.8 m up the face, on the line the machine faces.
# Soil: loam (intact face 65 deg).
name: crater
description: "Fig. 9 (b): 40 deg bank cut back to a 30 deg face with a crater 0.7 m in radius, 0.25 m deep (loam)"

machine: ../machines/hx300.yaml

site:
  area: {x: [-6, 12], y: [-9, 7]}
  cell: 0.1
  ground: {kind: slope, angle: 40, direction: 0, toe: 5.6, height: 1.3}

target:
  kind: slope_crater
  angle: 30
  direction: 0
  toe: 6.0
  height: 1.0
  crater_centre: [6.8, 0.0]   # 0.8 m up the face, on the line the machine faces
  crater_radius: 0.7          # m
  crater_depth: 0.25          # m

roi: {kind: rectangle, centre: [6.75, 0.0], depth: 2.5, width: 2.0, heading: 0}

tolerances:
  tip_grading_threshold: 0.30
  final: 0.10
  fraction: 0.98
  inspection: {max_mean_abs_error: 0.10, max_error_std: 0.08, min_coverage: 0.9}

base_locations:
  - {x: 0.0, y: 0.0}

dump_site: {x: 2.5, y: -5.5, radius: 2.3, release_height: 1.5}   # on the level ground beside the machine

inspection: {swing_range: 60, boom_angle: 30, stereo_pairs: 12}

plugins:
  mapping: kalman_grid
  planning: dfs_astar
  mpc: osqp
  inspection: mvs_two_step

backend: {kind: sim, soil: loam}

executive:
  tick_rate_hz: 10
  max_duration_s: 900
  max_dig_cycles: 25
  max_inspections: 2
