# python -m torchrl_warmstart.frontier [key=value ...]
defaults:
  # the solver before the env: env=<X> brings X's solver group (conf/env/<X>.yaml);
  # an explicit solver= wins
  - solver: cobyla
  - env: f1tenth
  - warmstart: classical       # classical | all (needs warmstart.checkpoint) | ...
  - override hydra/job_logging: console   # the log file starts once the command accepts its dir
  - override hydra/help: frontier
  - _self_

methods: ${warmstart.methods}
checkpoint: ${warmstart.checkpoint}
fast_inference: true           # run a learned policy through its numpy twin
seed: 0                        # plant noise of the laps (and torch)

# (a) closed loop: full laps from rest of every method at every cap, on these tracks
scenes: [Nuerburgring, BrandsHatch, Melbourne]
tracks: null                   # deprecated name of scenes (still accepted, with a warning)
caps: [1, 5, 10, 25, 50, 100, 200]
max_steps: null                # hard stop per lap (null: the env's own truncation)

# env=nav solver=mppi: the MPPI sample ladder instead (caps are K; set caps=[10,25,50,100,200]
# reference_cap=200); per (start, K): goals, hit-free episodes, hit steps, steps, ms/step
nav_maps: null                 # navigation maps of the ladder (null: scenes= when given, else env.test_maps)
seeds: null                    # navigation episode seeds (null: [seed])

# the headline: the smallest cap at which the candidate matches the baseline
candidate: learned
baseline: previous
reference_cap: 100

# (b) open loop: best cost after k evaluations / a reference cost, on fixed states
anytime:
  scenes: ${oc.select:env.test_tracks,null}   # states are drawn from these (zero-shot) tracks
  tracks: null                 # deprecated name of anytime.scenes
  states_per_track: 20
  drive_steps: 1500            # a previous-solution MPC drives this far from rest ...
  sample_cap: 100              # ... at this cap, and the states are drawn from its steps
  skip: 50                     # after the launch from rest
  seed: 0                      # which steps are drawn
  evals: [1, 2, 5, 10, 25, 51, 75, 100, 150, 200]   # 51 = COBYLA's initial simplex (2H + 1)
  reference_cap: 1000          # the expert: this many evaluations from zeros, no early stop
  taus: [0.1, 0.5]             # data-profile tolerances: best <= (1 + tau) reference

threads: 1                     # torch threads for the policy (a small MLP: 1 is fastest)
progress_bar: true
overwrite: false               # output_dir holds an earlier frontier: replace it (else refused)
output_dir: outputs/frontier/${now:%Y-%m-%d_%H-%M-%S}  # .hydra/ and the log go here too

hydra:
  run:
    dir: ${output_dir}
  sweep:
    dir: multirun/frontier/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  output_subdir: null          # .hydra/ is written by the command into its output directory
  callbacks:
    preflight:   # a -m sweep whose jobs share one output_dir is refused before any job
      _target_: torchrl_warmstart.infra.run_dirs.MultirunPreflight
    job_errors:  # a refused job prints its error and the sweep goes on; exit 2 at the end
      _target_: torchrl_warmstart.infra.cli.MultirunErrors
    output_dir:  # a directory under a file or read-only: one line, before Hydra makes it
      _target_: torchrl_warmstart.infra.cli.OutputPreflight
