# The expert of Algorithm 1 / the DAgger labeller: the same COBYLA MPC, started from all
# zeros, early stop off, many evaluations.
max_evals: 400
early_stop: false
# The initial trust radius of the expert's zeros start (the warm-started MPC keeps the
# solver group's 0.1: a good guess needs a small one). COBYLA never enlarges its radius,
# and a plan through a hairpin needs steer near the bound, ~1.0 away from zeros in scaled
# units: from zeros with 0.1 the cap-400 expert leaves Hockenheim at 46% (3/3 seeds), 0.3
# too; 0.5 completes Hockenheim (|xte| 0.024 m) and hairpin_0 (0.028 m). Training tracks
# and generated hairpins only.
rhobeg: 0.5
# The DAgger gate queries this expert when the guess's plan quality (accumulated |xte|, m)
# is above this (the expert's own plans: median 0.33 m, 90th percentile 1.5 m).
gate_threshold: 1.0
