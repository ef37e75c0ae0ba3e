# The expert of Algorithm 1 / the DAgger labeller for MPPI: the solver group with 10x the
# samples and 10x the iterations, started from all zeros (make_mppi_expert).
# One solve on one thread of a busy 2-core CPU (30 states of straight_1 / curved_3 closed
# loops, dt 0.1): median 0.87 s, 0.57-1.41 s. On 5 states of curved_2, 1000 x 5 reached
# the same plan costs (within 0.5%) in about 1/4 of the time. device: auto (the solver
# group's) puts it on CUDA when there is one.
name: mppi
num_samples: 2000
iterations: 10
# The DAgger gate queries this expert when the guess's plan has an unweighted obstacle +
# border cost above this (0 beyond every margin, < 1 per step inside a margin, >= 100 per
# step in contact). The 2000 x 10 expert's own plans on 30 closed-loop states: median 0.02,
# up to 1.7 without contact; a threshold between 2 and 100 thus queries the guesses whose
# plan touches an obstacle or border and not those the expert cannot improve.
gate_threshold: 10.0
