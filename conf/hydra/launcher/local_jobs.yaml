# Multirun jobs as submitit jobs on this machine (one process each, all started at once),
# with the project's defaults over hydra-submitit-launcher's `submitit_local`
# (pip install -e .[slurm]): the same job files and logs as on SLURM, without a cluster.
#   python -m torchrl_warmstart.train -m +exp=smoke ablation=full,no_rl hydra/launcher=local_jobs
defaults:
  - submitit_local
  - _self_

timeout_min: 720            # the plugin's 60 min would kill a full-scale run
cpus_per_task: 1            # runs are single-threaded (threads=1)
stderr_to_stdout: true
