# python -m torchrl_warmstart.evaluate [key=value ...]
defaults:
  # the solver before the env: env=<X> brings X's solver group (conf/env/<X>.yaml);
  # an explicit solver= wins
  - solver: cobyla
  - env: f1tenth
  - warmstart: classical      # classical | zeros | previous | learned | all
  - override hydra/job_logging: console   # the log file starts once the command accepts its dir
  - override hydra/help: evaluate
  - _self_

scenes: null                   # scene names (scenes=[Nuerburgring]); null: the env group's test scenes
tracks: null                   # deprecated name of scenes (still accepted, with a warning)
methods: ${warmstart.methods}  # or an explicit list: methods=[zeros,learned]
caps: [100, 200]
seeds: [0, 1, 2]
checkpoint: ${warmstart.checkpoint}  # a trained policy, for method "learned"
max_steps: null                # hard stop per lap (null: the env's own truncation)
n_jobs: 1                      # parallel laps (1 keeps solve timings clean)
threads: 1                     # torch threads for the policy (a small MLP: 1 is fastest)
fast_inference: true           # run a learned policy through its numpy twin (NumpyWarmStart)
progress_bar: true
save_records: true             # per-step CSV of every lap
overwrite: false               # output_dir holds another evaluation: delete it first (else refused)
output_dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}  # .hydra/ and the log go here too

hydra:
  run:
    dir: ${output_dir}
  sweep:
    dir: multirun/evaluate/${now:%Y-%m-%d_%H-%M-%S}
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
