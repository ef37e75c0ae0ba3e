# The obstacle-map navigation plant (Domain B, torchrl_warmstart.problems.navigation.env).
# Built by torchrl_warmstart.builders_nav (make_maps / make_nav_plant / make_nav_env).
name: navigation
map_dir: null              # a directory with train/ and test/ map JSONs; null: assets/maps
train_maps: [straight_0, straight_1, curved_2, curved_3]
test_maps: [straight_100, straight_101, straight_102, curved_103, curved_104, curved_105]
# Vehicle: the paper's kinematic bicycle, as in env/f1tenth.yaml ...
wheelbase: 2.89            # m
v_max: 10.0                # m/s
v_min: 0.0                 # no reversing
noise_std: 0.01            # Gaussian noise on each of the 4 state updates (plant only)
# ... except the step: dt is both the plant's control period and the MPPI model's step,
# so with H = 25 it sets how far the plan looks ahead (H dt). The paper's dt for this
# domain is not known to us. dt = 0.02 looks 0.5 s (4 m at 8 m/s) ahead, less than the
# 6.4 m needed to brake from 8 m/s: plain MPPI collided on 7 of 12 runs. A sweep on the
# 4 train maps x 2 spawns (K = 200, 1 iteration, from rest, one seed each):
#   dt     zeros: hit-free / hit steps   previous solution: hit-free / hit steps / s to goal
#   0.05   3/8 / 40                      5/8 / 213 (stuck in contact on curved_2) / 12.5
#   0.075  3/8 / 13                      8/8 / 0 / 9.2
#   0.1    5/8 / 14                      8/8 / 0 / 9.4
# (all 48 runs reached the goal). 0.1 s: 2.5 s / 20 m of lookahead, a 10 Hz control rate.
dt: 0.1                    # s
steer_max: 0.6             # rad: the MPPI solver's bound (its samples are clipped to it)
throttle_max: 5.0          # m/s^2
vehicle_radius: 1.0        # m: the disc of the hit test and of the MPPI cost (the maps'
                           # generator keeps every gap passable for it)
n_beams: 16                # range readings, beam 0 straight ahead, counter-clockwise ...
max_range: 15.0            # m ... clipped here
fov: null                  # rad; null: the full circle
random_start: false        # true: random collision-free poses on the road (expert data,
                           # fine-tuning); evaluation starts at the spawns
v0: 0.0                    # m/s at a spawn: from rest
max_steps: null            # default: 3x the steps of the road length at v_max
terminate_on_hit: false    # the paper counts hits: the episode goes on (no contact model)
# reward = -(MPPI running cost of the step, the solver's weights) + progress * (distance
# to the goal decrease, m) + goal_bonus on reaching the goal (see NavigationEnv)
reward:
  progress: 1.0
  goal_bonus: 10.0
