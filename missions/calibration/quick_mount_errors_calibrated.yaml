# yaml-language-server: $schema=../../docs/schema/mission.schema.json
#
# quick_mount_errors.yaml with the calibration of its machine (earthcut calibrate sim): the
# mapping and inspection compose the sensors' poses from the calibrated mounts and boom-angle
# offset instead of the machine file's. Figures: docs/calibration.md, "The calibration in use".
name: quick_mount_errors_calibrated
description: the quick mission on a machine whose LiDARs and boom IMU are off the machine file, calibrated extrinsics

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

# written by: earthcut calibrate sim missions/quick.yaml --out DIR (seed 0; DIR/calibration.yaml copied here)
calibration: {file: calibration_files/quick_sim.yaml}

backend: {kind: sim, mount_errors: true}   # the LiDARs truly mounted 2.6-4.2 cm, 0.5-0.6 deg off; the boom angle read 0.35 deg high

executive:
  tick_rate_hz: 10
  max_duration_s: 900
  max_dig_cycles: 20
