# COBYLA path-tracking MPC (Domain A).
defaults:
  - stop: cost_or_converge # solver/stop=cost|converge|stall|near_target|paper|quality|quality_and_cost (docs/stop_rules.md)
  - _self_

name: cobyla
backend: scipy_fortran     # scipy_fortran | scipy | nlopt | nlopt_bobyqa | nlopt_newuoa | nlopt_sbplx
horizon: 25
max_evals: 100             # the paper's caps: 100 and 200
# Move blocking: k control knots over the horizon (null: every step a variable)
blocking: 5
rhobeg: 0.1                # initial trust radius (control-bound units); a rule with rhobeg/rhoend sets its own
rhoend: 1.0e-4
v_ref: 10.0                # m/s: the speed reference's cap
# Curvature-limited speed reference: v(s) = min(v_ref, sqrt(a_lat_max R(s))), braking ahead
speed_profile:
  a_lat_max: 5.0           # m/s^2 in corners
  a_brake: 4.0             # m/s^2 of deceleration the reference asks for ahead of a corner
  half_window: 3           # curvature over +-3 waypoints
# Per-step weights of xte^2, heading^2, (v - v_ref)^2, dsteer^2, dthrottle^2
weights:
  xte: 10.0
  heading: 1.0
  speed: 0.1               # 0.01 with a constant reference; 0.1 so that the car follows the profile
  steer_rate: 1.0
  throttle_rate: 0.001
reward_mode: time          # time (paper: -solve time - xte) | evals (-n_evals/cap - xte, deterministic)
portfolio: null            # [guess, previous, zeros]: start from the best of these (MISO)
portfolio_guard: null      # keep the guess while its plan quality is <= this; null: cheapest
