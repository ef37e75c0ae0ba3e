# The expert of Algorithm 1 and the DAgger labeller: the COBYLA MPC from zeros
max_evals: 400
stop: null                 # the expert's stop rule: none (every solve spends max_evals)
# The trust radius of the expert's zeros start (0.5: it must reach full lock in hairpins)
rhobeg: 0.5
# The DAgger gate queries the expert above this plan quality (accumulated |xte|, m)
gate_threshold: 1.0
