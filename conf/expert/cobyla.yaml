# The expert of Algorithm 1 / the DAgger labeller: the same COBYLA MPC, started from all
# zeros, early stop off, many evaluations.
max_evals: 400
early_stop: false
# The DAgger gate queries this expert when the guess's plan quality (accumulated |xte|, m)
# is above this (the expert's own plans: median 0.33 m, 90th percentile 1.5 m).
gate_threshold: 1.0
