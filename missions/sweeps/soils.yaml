# The 45 deg face (missions/landscapes/face45.yaml) in each of the simulator's three soil presets,
# with two seeds each: 6 runs of several minutes each (docs/sweeps.md).
#
#   earthcut sweep missions/sweeps/soils.yaml --out runs/sweeps/soils
#
# writes runs/sweeps/soils/results.csv, summary.md (success rate and final error by soil and by
# seed, with the spread across seeds) and error_by_backend.soil.png, error_by_seed.png.
name: soils
description: "face45 in sandy loam, loam and clay loam, seeds 0 and 1"

missions:
  - ../landscapes/face45.yaml      # files or globs, relative to this file

combine: grid                      # every soil with every seed (list: the i-th value of each axis together)
axes:
  backend.soil: [sandy_loam, loam, clay_loam]   # a dotted path into the mission: the sim backend's soil preset
  seed: [0, 1]                                  # the run's seed (earthcut run --seed)

wall_limit_s: 3600                 # a run still going after an hour of wall time is killed: status timeout
