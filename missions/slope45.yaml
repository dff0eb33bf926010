# yaml-language-server: $schema=../docs/schema/mission.schema.json
#
# The paper's experiment (section VIII): cut a 45 deg upward slope, 3.5 m wide and
# 1.5 m high, from three base locations, to 10 cm, and inspect it with the onboard
# stereo camera. Site frame: x forward from the first base location, z up.
#
# The site is a bank of loose soil rising at about 40 deg from 4.2 m in front of the
# machine to 3.5 m high. The target cuts it back to a 45 deg face from 5.5 m to 7.0 m
# with a level bench at 1.5 m behind it; inside the 3.5 m x 3 m ROI that removes about
# 11 m^3 of bank — some 9-11 loads of the 1.27 m^3 bucket, three or four per base
# location. The crawler moves sideways along the face (3.5 m steps, more than its
# 3.2 m width); the dump site is behind the middle base location, in reach of all three.
name: slope45
description: 45 deg upward slope, 3.5 m wide and 1.5 m high, three base locations (paper, section VIII)

machine: machines/hx300.yaml

site:
  area: {x: [-8, 14], y: [-6, 13]}
  cell: 0.1
  ground:
    kind: uneven
    amplitude: 0.05          # m, loose soil and gravel
    wavelength: 1.5          # m
    seed: 7
    base: {kind: slope, angle: 40, direction: 0, toe: 4.2, height: 3.5}

target: {kind: slope, angle: 45, direction: 0, toe: 5.5, height: 1.5}

roi: {kind: rectangle, centre: [6.5, 3.5], depth: 3.0, width: 3.5, heading: 0}

tolerances:
  tip_grading_threshold: 0.50   # m: switch to tip grading once within this of the target
  final: 0.10                   # m: digging ends when |error| < 10 cm everywhere in the ROI
  inspection: {max_mean_abs_error: 0.10, max_error_std: 0.08, min_coverage: 0.9}

base_locations:
  - {x: 0.0, y: 0.0, yaw: 0}
  - {x: 0.0, y: 3.5, yaw: 0}
  - {x: 0.0, y: 7.0, yaw: 0}

dump_site: {x: -4.5, y: 3.5, release_height: 1.5}

inspection:
  swing_range: 60      # deg, swing-only sweep (+-30 deg about the ROI)
  boom_angle: 35       # deg, held fixed: the camera looks at the face's middle, the stretched stick
                       # and curled bucket stay above the bank behind it
  stereo_pairs: 12

plugins:
  mapping: kalman_grid
  planning: dfs_astar
  mpc: osqp
  inspection: mvs_two_step

backend: {kind: sim}

executive:
  tick_rate_hz: 10
  max_duration_s: 14400
  max_dig_cycles: 80
  max_inspections: 3
