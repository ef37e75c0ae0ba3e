# The race-track plant (Domain A). Vehicle: the paper's kinematic bicycle.
defaults:  # this problem's solver group: what env=f1tenth brings without solver=
  - override /solver@_global_.solver: cobyla
  - _self_
name: path_tracking
track_dir: null            # extra directory searched first for <Track>_centerline.csv
train_tracks: [Zandvoort, Sochi, Hockenheim]
test_tracks: [Nuerburgring, BrandsHatch, Oschersleben, Shanghai, Melbourne, Catalunya, IMS]
wheelbase: 2.89            # m
dt: 0.02                   # s
v_max: 10.0                # m/s (speed cap)
v_min: 0.0                 # no reversing
noise_std: 0.01            # Gaussian noise on each of the 4 state updates (plant only)
# Steering bound: R = L / tan(steer); 1.4 rad turns on 0.50 m (R = 0.8 m hairpins need 1.30)
steer_max: 1.4             # rad
throttle_max: 5.0          # m/s^2 (0 -> 10 m/s in 2 s)
lookahead_points: 10       # centerline points in the observation ...
lookahead_spacing: 0.5     # ... every 0.5 m: 5 m ahead = one horizon at full speed
random_start: false        # evaluation laps start at waypoint 0
v0: 0.0                    # start from rest
max_steps: null            # default: 3x the steps of a lap at v_max
