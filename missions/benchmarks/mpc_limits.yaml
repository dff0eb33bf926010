# The paper's ablation (Fig. 10c): the same mission tracked by the MPC under the power, pump-flow
# and stroke limits (osqp; and ilqr_al, the paper's iLQR with an augmented Lagrangian) and by the
# same tracker without them (unconstrained), on the hx300 with pumps of 160 L/min each instead
# of 250 (the machine file inlined in each run's mission, with that one value changed), so that
# the planner's references ask for more oil than there is. The first 120 s of machine time of the quick mission, two seeds:
# the peak power and flow the simulator's own valves drew, against the limits.
#
#   earthcut sweep missions/benchmarks/mpc_limits.yaml
name: mpc_limits
description: "quick, 160 L/min pumps, 120 s: osqp, ilqr_al and unconstrained, seeds 0 and 1"

missions:
  - ../quick.yaml

axes:
  machine.hydraulics.pump_flow_lpm: [160]
  plugins.mpc: [osqp, ilqr_al, unconstrained]
  seed: [0, 1]

max_duration_s: 120
wall_limit_s: 1800
run_log: false
summary_figures: [max_power_ratio, max_flow_ratio, cycles]
