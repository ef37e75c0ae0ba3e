# COBYLA path-tracking MPC (Domain A).
defaults:
  - stop: converge         # conf/solver/stop/{converge,cost,paper,stall,near_target,quality,quality_and_cost}.yaml:
                           # solver/stop=cost (the previous default), solver/stop=paper (the paper's)
  - _self_

name: cobyla
backend: scipy_fortran     # scipy_fortran | scipy | nlopt | nlopt_bobyqa | nlopt_newuoa | nlopt_sbplx
                           # (benchmarks/bench_cobyla.py, benchmarks/bench_warm.py)
horizon: 25
max_evals: 100             # the paper's caps: 100 and 200
# Move blocking: k control knots over the 25 steps, linearly interpolated (null: the
# paper's 25 x 2 variables). Measured on the training tracks (benchmarks/bench_warm.py,
# bench_stop.py, cap 100): k = 5 solves in 0.07x the time of 25 x 2 and reaches a lower
# cost (median 1.24-1.34x a cap-1000 reference vs 1.88-2.23x, zeros / previous starts);
# in closed loop it completes 3/3 training laps (25 x 2: not Hockenheim's hairpin) with
# mean |xte| 0.025-0.029 m (25 x 2: 0.036 m on Zandvoort); k = 3 tracks worse (0.036-0.042 m).
blocking: 5
# Legacy switch: false disables the stop rule (the expert); the rule itself is solver.stop
# (defaults list above). early_stop_xte is read only by code that predates solver.stop.
early_stop: true
early_stop_xte: 0.1        # m, accumulated |xte| over the plan
rhobeg: 0.1                # initial trust radius, in units of the control bounds (0.02-0.3 move
                           # k = 5 costs by < 0.2x, with no consistent direction: bench_warm.py);
                           # the default rule (stop: converge) sets its own rhobeg / rhoend
rhoend: 1.0e-4
v_ref: 10.0                # m/s: the speed reference's cap
# Curvature-limited speed reference (torchrl_warmstart/problems/path_tracking/tracks/speed_profile.py): v(s) =
# min(v_ref, sqrt(a_lat_max R(s))), then a backward pass so that it never asks for more than
# a_brake of deceleration (it slows before a corner, beyond the 5 m horizon). Why (measured
# on the training tracks and generated 1.2 m hairpins, cap 100, from rest): the kinematic
# model has no grip limit, so with a constant 10 m/s reference the car arrives at
# Hockenheim's R = 1.39 m hairpin at 9-10 m/s, where the whole 167 deg turn fits in one
# 0.5 s horizon and the solver finds no plan that turns in time (every start, the cap-1000
# expert included, left the track at 46% of the lap). With the reference (a_lat_max 5 m/s^2)
# and move blocking, zeros and previous starts complete Zandvoort, Sochi, Hockenheim and
# hairpin_0 (without it: zeros leaves Hockenheim); a_lat_max 10 loses Sochi for zeros,
# 20 loses Hockenheim. null: v_ref everywhere (the paper's cost).
speed_profile:
  a_lat_max: 5.0           # m/s^2 in corners
  a_brake: 4.0             # m/s^2 of deceleration the reference asks for ahead of a corner
  half_window: 3           # curvature over +-3 waypoints
# Per-step weights of xte^2, heading_error^2, (v - v_ref)^2, dsteer^2, dthrottle^2.
# xte dominates (5 cm of error ~ 0.5 m/s of speed deficit), heading keeps the plan
# parallel to the centerline, the small speed weight lets the car slow into corners,
# the rate terms smooth the plan (throttle in m/s^2 is ~4x steer in rad, hence smaller).
weights:
  xte: 10.0
  heading: 1.0
  speed: 0.1               # 0.01 with a constant reference; 0.1 so that the car follows the profile
  steer_rate: 1.0
  throttle_rate: 0.001
reward_mode: time          # time (paper: -solve time - xte) | evals (-n_evals/cap - xte, deterministic)
portfolio: null            # [guess, previous, zeros]: start from the best of these (MISO)
portfolio_guard: null      # a number: keep the guess while its plan quality (plan |xte| sum, m) is
                           # <= it, else the cheapest candidate; null: always the cheapest
