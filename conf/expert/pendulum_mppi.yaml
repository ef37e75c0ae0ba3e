# The expert of Algorithm 1 / the DAgger labeller for the pendulum: the solver group with
# more samples and iterations, started from all zeros.
name: mppi
num_samples: 1000
iterations: 5
