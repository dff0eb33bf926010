# yaml-language-server: $schema=../../docs/schema/mission.schema.json
#
# Paper Fig. 9 (c), uneven slope: the 30 deg face of slope30.yaml, 1 m high, with smooth bumps of
# 4 cm (standard deviation) at a 0.8 m wavelength (the paper's third inspection scenario, the same
# bumps as backends/sim/inspection_scene.py: seed 3), cut from a 40 deg bank. The bumps are part of
# the target.
#
# One base location; the site's floor stands 0.2 m above the target's (base_height) so that the
# bumps of the floor strip in front of the toe are below the ground too. Soil: loam (intact face 65 deg).
name: uneven
description: "Fig. 9 (c): 40 deg bank cut back to a 30 deg face with 4 cm bumps at 0.8 m (loam)"

machine: ../machines/hx300.yaml

site:
  area: {x: [-6, 12], y: [-9, 7]}
  cell: 0.1
  ground: {kind: slope, angle: 40, direction: 0, toe: 5.6, height: 1.1, base_height: 0.2}

target:
  kind: uneven
  amplitude: 0.04          # m, standard deviation of the bumps
  wavelength: 0.8          # m
  seed: 3
  base: {kind: slope, angle: 30, direction: 0, toe: 6.0, height: 1.0}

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
