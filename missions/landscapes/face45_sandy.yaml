# yaml-language-server: $schema=../../docs/schema/mission.schema.json
#
# A 45 deg face (the paper's slope angle, section VIII), 1 m high, in sandy_loam (docs/sim.md: intact
# faces stand at 60 deg): a 55 deg bank cut back to a 45 deg face with a level floor in front and a
# level bench behind. Stands for the paper's Fig. 9 (a) kind of landscape at the paper's own angle, and
# with its two siblings (face45*.yaml) for the three soil presets.
#
# Two base locations side by side, 1.1 m apart, the target's toe 6.5 m in front of their swing axes
# (the paper's layout, as in slope45.yaml); the bank's toe is 0.4 m in front of the target's, its crest 0.3 m above the bench.
name: face45_sandy
description: "45 deg face, 1 m high, cut from a 55 deg bank (sandy_loam)"

machine: ../machines/hx300.yaml

site:
  area: {x: [-6, 12], y: [-9, 7]}
  cell: 0.1
  ground: {kind: slope, angle: 55, direction: 0, toe: 5.6, height: 1.3}

target: {kind: slope, angle: 45, direction: 0, toe: 6.0, height: 1.0}

roi: {kind: rectangle, centre: [6.75, 0.0], depth: 2.5, width: 2.0, heading: 0}

tolerances:
  tip_grading_threshold: 0.30
  final: 0.10
  final_mean: 0.03   # m: and a finish, 3 cm mean over each share on the map (the issue's goal)
  final_p95: 0.06    # m: and 95 % of each share within 6 cm on the map (the issue's p95 goal)
  fraction: 0.98
  inspection: {max_mean_abs_error: 0.10, max_error_std: 0.08, min_coverage: 0.9}

base_locations:                 # side by side, 1.1 m apart, straight at the face (slope45.yaml's layout)
  - {x: -0.5, y: -0.55}
  - {x: -0.5, y: 0.55}

dump_site: {x: 2.5, y: -6.0, radius: 2.3, release_height: 1.5}   # on the level ground beside the machine

inspection: {swing_range: 60, boom_angle: 30, stereo_pairs: 12}

plugins:
  mapping: kalman_grid
  planning: dfs_astar
  mpc: osqp
  inspection: mvs_two_step

backend: {kind: sim, soil: sandy_loam}

executive:
  tick_rate_hz: 10
  max_duration_s: 900
  max_dig_cycles: 25
  max_inspections: 2
