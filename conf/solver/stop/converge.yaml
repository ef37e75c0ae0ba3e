# The default stop rule (issue 19; measured choice: docs/stop_rules.md). Converge: no early
# stop; COBYLA runs until its trust radius reaches rhoend (the cap still applies), from an
# initial radius matched to the start (torchrl_warmstart.mpc.stop.Converge). One rule for
# every start; only rhobeg follows the start (evaluate / frontier pass the start's name:
# torchrl_warmstart.mpc.stop.start_solver_overrides). rhobeg_by_start is each start's
# typical distance from the plan it converges to: the median max-norm distance, in the
# solver's scaled knots, from the start to a cap-400 (rhoend 1e-3) solve from that start, at
# 120 states of cap-100 previous-solution laps on Zandvoort, Hockenheim, generated_0
# (benchmarks/bench_start_distance.py): zeros 0.27, previous 0.07, learned
# (pretrained:f1_cobyla) 0.15 = rhobeg, the radius of every start not listed (and of solvers
# built without a start name, e.g. in training). Re-measure it for a new policy.
# Why the default (seed 0, cap 100, full laps on Zandvoort, Sochi, Hockenheim, generated_0):
# the previous start tracks at |xte| 0.0286 m (cost rule 0.0283; the constraint: within 10%
# of today's rule) with 57.9 evaluations per solve (cost: 63.8) and 9.9% of its solves at
# the cap (cost: 54.8%: the absolute target is out of reach at half the states); zeros
# completes all four laps (cost: 3/4). rhoend 0.01 saves more (42.7 evaluations) but tracks
# at 0.0308 m (+9%, +12% vs the 1.2-rad bound's 0.0276). A guess never stops at its first
# evaluation under this rule: a guess at a local optimum still pays the initial simplex
# (knots + 1 = 11 evaluations) and the radius reductions.
rule: converge
rhobeg: 0.15
rhoend: 0.005
rhobeg_by_start:
  zeros: 0.27
  previous: 0.07
