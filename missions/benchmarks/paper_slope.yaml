# The paper's experiment of section VIII (Fig. 10): the 45 deg slope, 3.5 m wide and 1.5 m high,
# from three base locations, with inspections; its real machine reached 7.4 cm mean |error|.
# Three seeds (sensor noise, odometry slip): 40-50 min of wall time per run on one core.
#
#   earthcut sweep missions/benchmarks/paper_slope.yaml --workers 3
name: paper_slope
description: "missions/slope45.yaml (the paper's section VIII), seeds 0, 1 and 2"

missions:
  - ../slope45.yaml

axes:
  seed: [0, 1, 2]

wall_limit_s: 10800                # three hours of wall time
summary_figures: [final_p95_abs_m, final_max_abs_m, final_within, goal_met, inspection_median_abs_m, cycles,
                  machine_time_s, max_power_ratio, max_flow_ratio]
