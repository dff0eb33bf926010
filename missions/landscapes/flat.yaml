# yaml-language-server: $schema=../../docs/schema/mission.schema.json
#
# Paper Fig. 9 (d), flat ground: lower uneven level ground (5 cm bumps at 1.5 m) by 0.3 m to a level
# formation over a 2.5 m x 2 m ROI — the paper's fourth inspection scenario, made by digging.
#
# One base location (on level ground the planes fanning out from it meet no face obliquely, so the lanes of
# the face missions buy nothing); the machine stands on the uneven ground itself. Soil: loam.
name: flat
description: "Fig. 9 (d): uneven level ground lowered 0.3 m to a level formation (loam)"

machine: ../machines/hx300.yaml

site:
  area: {x: [-6, 12], y: [-9, 7]}
  cell: 0.1
  ground: 
    kind: uneven
    amplitude: 0.05          # m
    wavelength: 1.5          # m
    seed: 5
    base: {kind: plane, height: 0.0}

target: {kind: plane, height: -0.3}

roi: {kind: rectangle, centre: [6.75, 0.0], depth: 2.5, width: 2.0, heading: 0}

tolerances:
  tip_grading_threshold: 0.30
  final: 0.10
  final_mean: 0.03   # m: and a finish, 3 cm mean over each share on the map (the issue's goal)
  final_p95: 0.06    # m: and 95 % of each share within 6 cm on the map (the issue's p95 goal)
  fraction: 0.98
  inspection: {max_mean_abs_error: 0.10, max_error_std: 0.08, min_coverage: 0.9}

base_locations:                 # one: level ground has no face for the planes to cross obliquely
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
