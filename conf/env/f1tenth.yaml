# The race-track plant (Domain A). Vehicle: the paper's kinematic bicycle.
name: path_tracking
track_dir: null            # extra directory searched first for <Track>_centerline.csv
train_tracks: [Zandvoort, Sochi, Hockenheim]
test_tracks: [Nuerburgring, BrandsHatch, Oschersleben, Shanghai, Melbourne, Catalunya, IMS]
wheelbase: 2.89            # m
dt: 0.02                   # s
v_max: 10.0                # m/s (speed cap)
v_min: 0.0                 # no reversing
noise_std: 0.01            # Gaussian noise on each of the 4 state updates (plant only)
# Steering bound: the kinematic bicycle turns on R = L / tan(steer), L = 2.89 m
# (../shared/tracks/README.md). The tightest corner of the ten tracks (Hockenheim, R = 1.39 m)
# needs 1.12 rad, the generated R = 0.8 m hairpins (hairpin_<seed>_r0.8-1) 1.30 rad; 1.4 rad
# turns on 0.50 m. Measured (docs/stop_rules.md, seed 0, cap 100, two R = 0.8 m hairpin
# tracks): with 1.2 rad the learned start left both and previous tracked at |xte| 0.27 / 0.06 m;
# with 1.4 rad learned and previous complete both at 0.02-0.03 m.
steer_max: 1.4             # rad
throttle_max: 5.0          # m/s^2 (0 -> 10 m/s in 2 s)
lookahead_points: 10       # centerline points in the observation ...
lookahead_spacing: 0.5     # ... every 0.5 m: 5 m ahead = one horizon at full speed
random_start: false        # evaluation laps start at waypoint 0
v0: 0.0                    # start from rest
max_steps: null            # default: 3x the steps of a lap at v_max
