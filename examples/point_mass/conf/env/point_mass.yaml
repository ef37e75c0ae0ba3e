# A point mass tracking a moving reference (examples/point_mass/point_mass.py).
defaults:  # this problem's solver group: what env=point_mass brings without solver=
  - override /solver@_global_.solver: point_mass
  - _self_
name: point_mass:PointMassProblem  # module:Class, found on PYTHONPATH
# A scene is a reference: kind 0 a circle, 1 a figure eight, of radius (m) at omega (rad/s).
scenes:
  circle: {kind: 0, radius: 2.0, omega: 0.5}
  eight: {kind: 1, radius: 2.0, omega: 0.4}
  fast_circle: {kind: 0, radius: 1.5, omega: 0.9}
train_scenes: [circle, eight]
test_scenes: [fast_circle]
dt: 0.1                    # s, the control period
u_max: [4.0, 4.0]          # m/s^2, the acceleration bound per axis
noise_std: 0.02            # m/s of velocity noise per step
max_steps: 100             # steps per episode
lost_distance: 2.0         # m behind the reference: the episode failed
random_start: false        # random phase and offset (expert data and fine-tuning set it)
