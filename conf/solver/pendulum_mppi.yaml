# The generic torchrl_warmstart.mpc.mppi.MPPISolver on the pendulum model
name: mppi
horizon: 25
num_samples: 128           # K per iteration
iterations: 1
temperature: 1.0           # lambda of the softmax weights (cost units)
noise_sigma: [2.0]         # std of the torque perturbations (N m)
perturbation_cost: false
# running cost per step: angle e^2 + velocity theta_dot^2 + torque u^2 (e: error to upright)
weights:
  angle: 1.0
  velocity: 0.1
  torque: 0.001
device: cpu
seed: null                 # the solver's own generator; null: the env seed
reward_mode: plant         # the transform keeps the plant's reward (minus the running cost)
