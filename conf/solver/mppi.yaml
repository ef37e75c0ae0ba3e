# Batched torch MPPI navigation MPC (Domain B): the guess is its nominal sequence
name: mppi
horizon: 25
num_samples: 200           # K per iteration
iterations: 1              # standard MPPI: one update per control step
temperature: 1.0           # lambda of the softmax weights (cost units)
noise_sigma: [0.3, 1.5]    # std of the (steer rad, throttle m/s^2) perturbations
noise_beta: 0.0            # AR(1) time correlation of the perturbations (0: white noise)
perturbation_cost: false   # the paper's objective only (no information-theoretic term)
v_ref: 8.0                 # m/s
# Per-step cost weights (obstacles and borders dominate; vehicle_radius from env)
weights:
  throttle: 0.01
  steer: 0.1
  speed: 0.1
  obstacle: 1.0
  border: 1.0
  goal: 1.0
  goal_steps: 3
  obstacle_margin: 0.5
  border_margin: 0.3
  collision: 100.0
device: auto               # CUDA when available, else CPU
seed: null                 # the solver's own generator; null: the env seed
portfolio: null            # [guess, previous, zeros]: start from the best of these (MISO)
portfolio_guard: null      # keep the guess while its plan quality is <= this; null: cheapest
fallback: null             # split: half the samples around the guess, half around the shifted
                           # previous plan, one weighted update (safe by design); previous: return
                           # the shifted previous plan when the plan from the guess costs more
fallback_guard: null       # with a fallback: keep the plan from the guess while its quality <= this
reward_mode: plant         # the transform keeps the plant's reward (no solve-time term)
