# The paper's Table II as missions: the quick mission (a 2 m x 2 m cut, then an inspection with
# 12 stereo pairs over a 60 deg swing) inspected by the two-step multi-view stereo (the paper's),
# single-view stereo and the LiDARs alone, two seeds each. The inspection median error is
# against the simulator's true terrain; an inspection that fails its tolerance sends the
# mission back to digging, as the tree does. About 15 min of wall time on two cores.
#
#   earthcut sweep missions/benchmarks/inspection.yaml
name: inspection
description: "the quick mission inspected by mvs_two_step, single_view and lidar_only, seeds 0 and 1"

missions:
  - ../quick.yaml

axes:
  plugins.inspection: [mvs_two_step, single_view, lidar_only]
  seed: [0, 1]

wall_limit_s: 1800
run_log: false
summary_figures: [inspection_median_abs_m, inspections, inspections_passed, cycles]
