# The landscape set: the eight small missions of missions/landscapes/ (the kinds of landscape of
# the paper's Fig. 9, faces from 30 to 60 deg, the three soil presets), each with seed 0.
# Section "Missions across landscapes, faces and soils" of docs/results.md is this sweep's
# summary.md; about 20 min of wall time on two cores.
#
#   earthcut sweep missions/benchmarks/landscapes.yaml
name: landscapes
description: "the eight landscape missions (missions/landscapes/), seed 0"

missions:
  - ../landscapes/*.yaml

axes:
  seed: [0]

wall_limit_s: 3600
run_log: false
summary_figures: [final_p95_abs_m, final_within, goal_met, cycles, machine_time_s, max_power_ratio, max_flow_ratio]
