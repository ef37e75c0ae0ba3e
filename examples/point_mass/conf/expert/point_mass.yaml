# The expert: the same MPC from zeros, no stop rule, a higher cap.
max_evals: 150
rhobeg: 0.5
gate_threshold: 0.2        # m of mean plan position error above which DAgger queries it
