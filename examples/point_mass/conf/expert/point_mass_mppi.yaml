# The MPPI expert: more samples and iterations, from zeros.
num_samples: 256
iterations: 3
gate_threshold: 0.2        # m of mean plan position error above which DAgger queries it
