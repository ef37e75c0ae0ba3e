# COBYLA on the point-mass objective.
name: cobyla
horizon: 15                # steps of dt (1.5 s)
max_evals: 40              # the evaluation cap
stop: {rule: quality_below, threshold: 0.05}  # m of mean plan position error
blocking: 3                # move-blocking knots (null: every step is a variable)
rhobeg: 0.2                # initial trust radius (units of a_max)
rhoend: 1.0e-4
w_pos: 10.0                # weight of the squared position error
w_u: 0.01                  # weight of the squared acceleration
reward_mode: evals         # -n_evals / cap - |error| (deterministic)
