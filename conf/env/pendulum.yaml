# Pendulum swing-up: theta'' = -g/l sin(theta) - b theta' + u/(m l^2), theta = 0 down
defaults:  # this problem's solver group: what env=pendulum brings without solver=
  - override /solver@_global_.solver: pendulum_mppi
  - _self_
name: pendulum
dt: 0.05                   # s: the control period and the model's step (H dt = 1.25 s)
gravity: 9.81              # m/s^2
u_max: [4.0]               # N m of torque: below m g l = 9.81 N m, so the swing-up needs pumping
noise_std: 0.01            # rad/s of Gaussian noise on theta_dot per step (plant only)
upright_tol: 0.1           # rad: |angle error| that counts as upright ...
hold_steps: 20             # ... for this many consecutive steps (1 s): success
max_steps: 300             # 15 s per episode
random_start: false        # true: theta uniform on the circle, |theta_dot| <= random_speed
random_speed: 2.0          # rad/s (expert data, fine-tuning); evaluation starts at rest, down
# A scene is a named pendulum variant (kg, m, 1/s).
scenes:
  default: {mass: 1.0, length: 1.0, damping: 0.1}
  heavy: {mass: 1.5, length: 1.0, damping: 0.1}
  long: {mass: 1.0, length: 1.5, damping: 0.1}
train_scenes: [default, heavy]
test_scenes: [long]
