# The obstacle-map navigation plant (Domain B)
defaults:  # this problem's solver group: what env=nav brings without solver=
  - override /solver@_global_.solver: mppi
  - _self_
name: navigation
map_dir: null              # a directory with train/ and test/ map JSONs; null: assets/maps
train_maps: [straight_0, straight_1, curved_2, curved_3]
test_maps: [straight_100, straight_101, straight_102, curved_103, curved_104, curved_105]
# Vehicle: the paper's kinematic bicycle, as in env/f1tenth.yaml ...
wheelbase: 2.89            # m
v_max: 10.0                # m/s
v_min: 0.0                 # no reversing
noise_std: 0.01            # Gaussian noise on each of the 4 state updates (plant only)
# The control period dt is also the MPPI model's step (H dt = the look-ahead)
dt: 0.1                    # s
steer_max: 0.6             # rad: the MPPI solver's bound (its samples are clipped to it)
throttle_max: 5.0          # m/s^2
vehicle_radius: 1.0        # m
n_beams: 16                # range readings, beam 0 straight ahead, counter-clockwise ...
max_range: 15.0            # m ... clipped here
fov: null                  # rad; null: the full circle
random_start: false        # true: random collision-free starts (expert data, fine-tuning)
v0: 0.0                    # m/s at a spawn: from rest
max_steps: null            # default: 3x the steps of the road length at v_max
terminate_on_hit: false    # the paper counts hits: the episode goes on (no contact model)
# reward = -(the MPPI running cost of the step) + progress * (distance gained) + goal bonus
reward:
  progress: 1.0
  goal_bonus: 10.0
