# COBYLA on the point mass's callables (compiled by numba).
name: cobyla
horizon: 15                # steps of dt (1.5 s)
max_evals: 40              # the evaluation cap
stop: {rule: quality_below, threshold: 0.05}  # m of mean plan position error
blocking: 3                # move-blocking knots (null: every step is a variable)
rhobeg: 0.2                # initial trust radius (units of u_max)
rhoend: 1.0e-4
weights: {position: 10.0, control: 0.01}  # of the squared position error and acceleration
reward_mode: evals         # -n_evals / cap - |error| (deterministic)
