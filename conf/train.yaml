# python -m torchrl_warmstart.train +exp=f1_cobyla [key=value ...]
# Phase 1 (expert data + behaviour cloning), Phase 2 (DDPG + gated DAgger), evaluation.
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
  - _self_

exp_name: default
seed: 0
resume: false               # continue the run in this run directory from its latest checkpoint
overwrite: false            # allow starting over in a non-empty run directory
device: cpu
threads: 1                  # torch intra-op threads (1: parallel multirun jobs don't oversubscribe)
# Expert data is shared by every run with the same env/expert/data settings (keyed by a hash),
# so an ablation multirun collects it once. Writes are atomic and resumable.
data:
  num_pairs: 20000
  shard_size: 500
  n_workers: 2
  seed: 0                   # data seed (independent of the run seed, so ablations share it)
  dir: ${oc.env:HOME}/.cache/torchrl_warmstart/expert
  # where the shards run (the bytes are the same on each; README "Scale out and deploy"):
  executor: local           # local (loky processes) | ray (pip install -e .[ray]) | submitit (.[slurm])
  ray_address: null         # ray: a running cluster ("auto", "ray://head:10001"); null: a local one
  slurm:                    # submitit: AutoExecutor settings (n_workers = jobs running at once)
    cluster: null           # null: SLURM when sbatch is found, else local processes; slurm | local | debug
    folder: null            # job files and logs; null: <data dir>/submitit
    timeout_min: 120
    cpus_per_task: 1
    mem_gb: 4
    partition: null
    additional_parameters: {}
  lock_timeout_s: null      # wait for another collection into the same dir (null: wait; 0: refuse)
progress_bar: true

hydra:
  run:
    dir: runs/${exp_name}/${ablation.name}/seed${seed}
  sweep:
    dir: runs/${exp_name}
    subdir: ${ablation.name}/seed${seed}
  job:
    chdir: false
