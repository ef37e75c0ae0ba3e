# Multirun jobs as submitit jobs on this machine (one process each, all at once)
defaults:
  - submitit_local
  - _self_

timeout_min: 720            # the plugin's 60 min would kill a full-scale run
cpus_per_task: 1            # runs are single-threaded (threads=1)
stderr_to_stdout: true
