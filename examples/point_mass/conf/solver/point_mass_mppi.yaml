# MPPI on the same callables (torch): solver=point_mass_mppi expert=point_mass_mppi
name: mppi
horizon: 15
num_samples: 64            # K per iteration (the cap)
noise_sigma: [2.0, 2.0]    # m/s^2 of acceleration perturbations
weights: {position: 10.0, control: 0.01}
reward_mode: plant         # -running cost of the step (MPPI's evaluations are fixed)
