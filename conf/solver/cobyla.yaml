# COBYLA path-tracking MPC (Domain A).
name: cobyla
backend: scipy_fortran     # scipy_fortran | scipy | nlopt (see benchmarks/bench_cobyla.py)
horizon: 25
max_evals: 100             # the paper's caps: 100 and 200
early_stop: true
early_stop_xte: 0.1        # m, accumulated |xte| over the plan
rhobeg: 0.1                # initial trust radius, in units of the control bounds
rhoend: 1.0e-4
v_ref: 10.0                # m/s
# Per-step weights of xte^2, heading_error^2, (v - v_ref)^2, dsteer^2, dthrottle^2.
# xte dominates (5 cm of error ~ 0.5 m/s of speed deficit), heading keeps the plan
# parallel to the centerline, the small speed weight lets the car slow into corners,
# the rate terms smooth the plan (throttle in m/s^2 is ~4x steer in rad, hence smaller).
weights:
  xte: 10.0
  heading: 1.0
  speed: 0.01
  steer_rate: 1.0
  throttle_rate: 0.001
reward_mode: time          # time (paper: -solve time - xte) | evals (-n_evals/cap - xte, deterministic)
portfolio: null            # [guess, previous, zeros]: start from the best of these (MISO)
