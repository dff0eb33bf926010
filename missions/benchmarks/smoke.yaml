# The smoke benchmark: two short missions, each with two seeds (4 runs of 20-60 s of wall
# time each). A check that the whole stack — executive, plugins, simulator and the sweep
# machinery — works end to end on this host, in a few minutes; tests/test_sweep_smoke.py
# runs it, kills it midway and resumes it.
#
#   earthcut sweep missions/benchmarks/smoke.yaml
#
# writes runs/sweeps/smoke/results.csv, summary.md and error_by_seed.png.
name: smoke
description: "a small level cut, without and with its inspection, seeds 0 and 1"

missions:
  - short/level_patch.yaml
  - short/level_patch_inspected.yaml

axes:
  seed: [0, 1]

wall_limit_s: 600                  # a run takes under a minute: ten minutes means it hangs
run_log: false
