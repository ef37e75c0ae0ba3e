# python -m torchrl_warmstart.reproduce [budget=default|full] [key=value ...]
# Both domains x all methods x 3 seeds (x both COBYLA caps), then the report.
# Each job is one `python -m torchrl_warmstart.train +exp=<domain> ablation=<a> seed=<s>`
# in <out_dir>/<domain>/<a>/seed<s>; the baselines (zeros, previous) are evaluated inside
# the `full` runs. Rerunning continues: finished runs are skipped, interrupted ones resume.
defaults:
  - budget: default        # default: <= 2 h on a 2-core CPU; full: the paper's scale
  - override hydra/help: reproduce
  - _self_

out_dir: runs/reproduce/${budget.name}
domains: [f1_cobyla, nav_mppi]
ablations: [no_bc, full, no_dagger, no_rl]   # longest first: better packing of the jobs
seeds: [0, 1, 2]
n_jobs: 2                  # parallel training jobs (each one single-threaded)
data_job_ablation: no_rl   # per domain, this ablation's seed-0 job runs first, alone: it
                           # collects the shared expert data (with data.n_workers workers)
report: true
dry_run: false             # print the jobs and stop
extra_overrides: []        # appended to every job, e.g. [logger=wandb]
launcher: local            # local: subprocesses here | submitit_local | submitit_slurm: one
                           # submitit job per run (pip install -e .[slurm]), n_jobs at once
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
