# yaml-language-server: $schema=../../docs/schema/mission.schema.json
#
# Paper Fig. 9 (c), uneven slope: a 40 deg bank with smooth bumps of 5 cm (standard deviation) at a
# 0.8 m wavelength (the paper's third inspection scenario's bumps, backends/sim/inspection_scene.py,
# a little rougher), cut back to the smooth 30 deg face of slope30.yaml, 1 m high. The bumps are in the
# ground the machine works, not in the design surface: bumps 0.8 m apart under a 1.45 m cutting edge
# cannot be cut by any straight-edged bucket (a plane's cut follows the highest target across the edge:
# from the target alone that leaves 5.9 cm mean over this ROI, docs/results.md).
#
# Two base locations side by side, 1.1 m apart, the target's toe 6.5 m in front of their swing axes
# (the paper's layout, as in slope45.yaml); the site's floor stands 0.2 m above the target's (base_height) so
# that no bump of the floor strip in front of the toe dips below the target. Soil: loam (intact face 65 deg).
name: uneven
description: "Fig. 9 (c): 40 deg bank with 5 cm bumps at 0.8 m cut back to a 30 deg face (loam)"

machine: ../machines/hx300.yaml

site:
  area: {x: [-6, 12], y: [-9, 7]}
  cell: 0.1
  ground:
    kind: uneven
    amplitude: 0.05          # m, standard deviation of the bumps
    wavelength: 0.8          # m
    seed: 3
    base: {kind: slope, angle: 40, direction: 0, toe: 5.6, height: 1.1, base_height: 0.2}

target: {kind: slope, angle: 30, direction: 0, toe: 6.0, height: 1.0}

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

backend: {kind: sim, soil: loam}

executive:
  tick_rate_hz: 10
  max_duration_s: 900
  max_dig_cycles: 25
  max_inspections: 2
