# yaml-language-server: $schema=../docs/schema/mission.schema.json
#
# slope45's finishing work alone: its site, target, ROI, base locations and dump site, the bank already
# roughed out to a 45 deg face 0.2 m in front of the target's and a bench 0.22 m above it, so every cycle
# is a grading pass across the face's crest and toe and the three lanes' passes shed into each other.
# It is where the toe mounds came from (soil poured by curl-outs at the crest, and part loads a dump did
# not let go of, spilled on the way back in: docs/results.md); ~9 min of wall time against slope45's 30-50.
name: slope45_finish
description: slope45 finishing only - its site roughed out to about 20 cm over the target, three base locations

machine: machines/hx300.yaml

site:
  area: {x: [-10, 14], y: [-6, 13]}
  cell: 0.1
  ground:
    kind: uneven
    amplitude: 0.02          # m
    wavelength: 1.5          # m
    seed: 7
    base: {kind: slope, angle: 45, direction: 0, toe: 5.3, height: 1.72}   # the target's face 0.2 m out, bench 0.22 m up

target: {kind: slope, angle: 45, direction: 0, toe: 5.5, height: 1.5}

roi: {kind: rectangle, centre: [6.5, 3.5], depth: 3.0, width: 3.5, heading: 0}

tolerances:
  tip_grading_threshold: 0.50   # m: switch to tip grading once within this of the target
  final: 0.10                   # m: digging at a base location ends when |error| < 10 cm over
  fraction: 0.98                #    98 % of its share on the map: soil that falls at the crest runs down
                                #    to the toe, and a few per cent of the cells can hide a mound there
  inspection: {max_mean_abs_error: 0.10, max_error_std: 0.08, min_coverage: 0.9}

base_locations:
  - {x: -1.0, y: 2.4, yaw: 0}
  - {x: -1.0, y: 3.5, yaw: 0}
  - {x: -1.0, y: 4.6, yaw: 0}

dump_site:
  vertices: [[-6.5, 9.9], [-8.1, 7.6], [-8.7, 5.5], [-8.8, 3.5], [-8.7, 1.5], [-8.1, -0.6], [-6.5, -2.9],
             [-4.1, 0.0], [-4.8, 1.3], [-5.0, 2.5], [-5.0, 4.5], [-4.8, 5.7], [-4.1, 7.0]]
  release_height: 2.0   # m: the pile stays at most 1.5 m high (the default 0.5 m below it)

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
