# python -m torchrl_warmstart.train +exp=f1_cobyla [key=value ...]
defaults:
  # the solver before the env: each env group names its problem's solver group
  # (`override /solver@_global_.solver: ...` in conf/env/<env>.yaml), so env=pendulum brings
  # solver=pendulum_mppi; an explicit solver= wins (docs/guide.md "Problem, solver, expert")
  - solver: cobyla          # the fast MPC the policy warm-starts (cap 100, early stop on)
  - env: f1tenth
  - expert: ${solver}       # the expert MPC of the same name: zeros, early stop off, high cap
  - policy: mlp
  - loss: ddpg_dagger
  - buffer: gated
  - collector: default
  - bc: default
  - logger: csv
  - ablation: full
  - eval: default
  - data: default
  - override hydra/job_logging: console   # the log file starts once the run is accepted
  - override hydra/help: train
  - _self_

exp_name: default
seed: 0
resume: false               # continue the run in this run directory from its latest checkpoint
overwrite: false            # allow starting over in a non-empty run directory
fork: false                 # with resume=true and a changed config: start a new run beside it
threads: 1                  # torch intra-op threads (1: parallel multirun jobs don't oversubscribe)
progress_bar: true

hydra:
  run:
    dir: runs/${exp_name}/${ablation.name}/seed${seed}
  sweep:
    dir: runs/${exp_name}
    subdir: ${ablation.name}/seed${seed}
  job:
    chdir: false
  # .hydra/ and the log are written by the command once it accepts the run directory
  # (a refused re-run leaves the old run's record untouched): torchrl_warmstart/infra/run_dirs.py
  output_subdir: null
  callbacks:
    preflight:   # a -m sweep checks every job's run directory before starting any
      _target_: torchrl_warmstart.infra.run_dirs.MultirunPreflight
    job_errors:  # a refused job prints its error and the sweep goes on; exit 2 at the end
      _target_: torchrl_warmstart.infra.cli.MultirunErrors
    output_dir:  # a directory under a file or read-only: one line, before Hydra makes it
      _target_: torchrl_warmstart.infra.cli.OutputPreflight
