# The pendulum's expert: more samples and iterations, from zeros
name: mppi
num_samples: 1000
iterations: 5
