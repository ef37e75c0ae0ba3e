# A point mass tracking a moving reference (examples/point_mass/point_mass.py).
name: point_mass:PointMassProblem  # module:Class, found on PYTHONPATH
train_scenes: [circle, eight]
test_scenes: [fast_circle]
dt: 0.1                    # s, the control period
a_max: 4.0                 # m/s^2, the acceleration bound per axis
noise_std: 0.02            # m/s of velocity noise per step
max_steps: 100             # steps per episode
lost_distance: 2.0         # m behind the reference: the episode failed
random_start: false        # random phase and offset (expert data and fine-tuning set it)
