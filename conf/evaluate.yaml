# python -m torchrl_warmstart.evaluate [key=value ...]
defaults:
  - env: f1tenth
  - solver: cobyla
  - warmstart: classical      # classical | zeros | previous | learned | all
  - _self_

scenes: null                   # scene names; null: the env group's test scenes
tracks: null                   # alias of scenes (tracks=[Zandvoort,Nuerburgring])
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
output_dir: ${hydra:runtime.output_dir}

hydra:
  run:
    dir: outputs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/evaluate/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
