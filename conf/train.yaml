# python -m torchrl_warmstart.train +exp=f1_cobyla [key=value ...]
defaults:
  - env: f1tenth
  - solver: cobyla          # the fast MPC the policy warm-starts (cap 100, early stop on)
  - expert: cobyla          # the expert MPC: zeros, early stop off, high cap
  - policy: mlp
  - loss: ddpg_dagger
  - buffer: gated
  - collector: default
  - bc: default
  - logger: csv
  - ablation: full
  - eval: default
  - data: default
  - _self_

exp_name: default
seed: 0
resume: false               # continue the run in this run directory from its latest checkpoint
overwrite: false            # allow starting over in a non-empty run directory
fork: false                 # with resume=true and a changed config: start a new run beside it
device: cpu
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
