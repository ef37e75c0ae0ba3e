# `python -m torchrl_warmstart.reproduce --help` (tests/test_help.py checks it)
app_name: torchrl_warmstart.reproduce
header: |
  python -m torchrl_warmstart.reproduce: the paper's experiment grid. Trains every
  domain x ablation x seed (one `python -m torchrl_warmstart.train` per job, two at a
  time), evaluates the learned start and the baselines, then writes the report (tables
  with paired Wilcoxon tests, figures) into <out_dir>/report. Rerunning continues:
  finished jobs are skipped, interrupted ones resume.

  Examples:
    python -m torchrl_warmstart.reproduce dry_run=true            # list the jobs, run nothing
    python -m torchrl_warmstart.reproduce                         # the default budget
    python -m torchrl_warmstart.reproduce "domains=[f1_cobyla]" "seeds=[0]" n_jobs=1
footer: |
  Hydra's own flags: --hydra-help. More: docs/guide.md "Reproducing the paper".
template: |
  ${hydra.help.header}
  == Config groups (group=option) ==
  budget      how big: default (full laps, sized for a 2-core CPU), full (the paper's scale)

  == Config (override any key: key=value) ==
  $CONFIG
  ${hydra.help.footer}
