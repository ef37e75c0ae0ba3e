# python -m torchrl_warmstart.reproduce [budget=default|full] [key=value ...]
defaults:
  - budget: default        # default: fits a 2-core CPU (its measured time: docs/guide.md "Reproducing the paper"); full: the paper's scale
  - override hydra/help: reproduce
  - _self_

out_dir: runs/reproduce/${budget.name}
domains: [f1_cobyla, nav_mppi]
ablations: [no_bc, full, cost, no_dagger, no_rl]   # cost: f1_cobyla's default; longest first
seeds: [0, 1, 2]
n_jobs: 2                  # parallel training jobs (each one single-threaded)
data_job_ablation: no_rl   # per domain, this ablation's seed-0 job runs first, alone
report: true
dry_run: false             # print the jobs and stop
extra_overrides: []        # appended to every job, e.g. [logger=wandb]
launcher: local            # local | submitit_local | submitit_slurm
submitit:                  # AutoExecutor settings for launcher=submitit_*
  folder: null             # job files and logs; null: <out_dir>/submitit
  timeout_min: 720
  cpus_per_task: 2         # the data job collects with data.n_workers=2 workers
  mem_gb: 8
  partition: null
  additional_parameters: {}

hydra:
  run:
    dir: ${out_dir}/.hydra_reproduce
  job:
    chdir: false
