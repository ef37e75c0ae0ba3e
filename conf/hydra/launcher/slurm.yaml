# Multirun jobs as one SLURM array job (hydra-submitit-launcher, pip install -e .[slurm])
defaults:
  - submitit_slurm
  - _self_

timeout_min: 720            # a full-scale training run takes hours (docs/guide.md "Reproducing the paper")
cpus_per_task: 2            # the job that collects expert data uses data.n_workers=2 workers
mem_gb: 8
stderr_to_stdout: true
array_parallelism: 256      # jobs running at once
