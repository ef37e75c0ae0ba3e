# The expert of Algorithm 1 and the DAgger labeller: 10x the samples and iterations
name: mppi
num_samples: 2000
iterations: 10
# The DAgger gate queries the expert above this obstacle + border cost of the guess
gate_threshold: 10.0
