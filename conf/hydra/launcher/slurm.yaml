# Multirun jobs as one SLURM array job, with the project's defaults over
# hydra-submitit-launcher's `submitit_slurm` (pip install -e .[slurm]):
#   python -m torchrl_warmstart.train -m +exp=f1_cobyla ablation=full,no_bc,no_dagger,no_rl \
#       seed=0,1,2 hydra/launcher=slurm hydra.launcher.partition=cpu
# Every key of the plugin's SlurmQueueConf can be overridden (hydra.launcher.<key>=...).
# Expert data is shared through data.dir: put it on a file system every node sees (the
# first job collects it under a lock, the others wait for it).
defaults:
  - submitit_slurm
  - _self_

timeout_min: 720            # a full-scale training run takes hours (README "budget=full")
cpus_per_task: 2            # the job that collects expert data uses data.n_workers=2 workers
mem_gb: 8
stderr_to_stdout: true
array_parallelism: 256      # jobs running at once
