# yaml-language-server: $schema=../../docs/schema/mission.schema.json
#
# missions/quick.yaml on a machine mounted as a real one is: the sim's LiDARs 2.6-4.2 cm and
# 0.5-0.6 deg off the machine file's mounts and its boom IMU reading 0.35 deg high (backend
# mount_errors, backends/sim/true_lidars.py), run with the machine file's nominal extrinsics.
# quick_mount_errors_calibrated.yaml is the same with the calibration earthcut calibrate sim
# made of this machine. Figures: docs/calibration.md, "The calibration in use".
name: quick_mount_errors
description: the quick mission on a machine whose LiDARs and boom IMU are off the machine file, nominal extrinsics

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

backend: {kind: sim, mount_errors: true}   # the LiDARs truly mounted 2.6-4.2 cm, 0.5-0.6 deg off; the boom angle read 0.35 deg high

executive:
  tick_rate_hz: 10
  max_duration_s: 900
  max_dig_cycles: 20
