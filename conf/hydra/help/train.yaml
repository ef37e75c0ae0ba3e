# `python -m torchrl_warmstart.train --help` (tests/test_help.py checks it)
app_name: torchrl_warmstart.train
header: |
  python -m torchrl_warmstart.train: train a learned warm start for an MPC solver and say
  whether it beats the classical starts. Four phases, each resumable: expert data (the
  expert MPC drives and its plans are stored), behaviour cloning, DDPG fine-tuning with a
  gated imitation loss, and an evaluation (learned vs zeros vs previous solution) that
  ends with a verdict table, <run dir>/summary.md and <run dir>/overview.png.

  Examples:
    python -m torchrl_warmstart.train +exp=smoke                    # whole pipeline, generated tracks
    python -m torchrl_warmstart.train +exp=f1_cobyla seed=1         # the main job (race tracks)
    python -m torchrl_warmstart.train +exp=nav_mppi ablation=no_rl  # navigation, BC only
    python -m torchrl_warmstart.train -m +exp=f1_cobyla ablation=full,no_rl seed=0,1,2 hydra/launcher=joblib hydra.launcher.n_jobs=2

  A run directory (default runs/<exp_name>/<ablation>/seed<seed>) that already holds a
  run needs resume=true (continue), fork=true (with resume: a changed config starts a
  new run beside it) or overwrite=true (start over).
footer: |
  Show an experiment's values: python -m torchrl_warmstart.train +exp=f1_cobyla --help
  (or --cfg job). Hydra's own flags: --hydra-help. More: docs/guide.md "Training";
  every command: python -m torchrl_warmstart.
template: |
  ${hydra.help.header}
  == Config groups (group=option) ==
  +exp        the experiment: f1_cobyla, nav_mppi, smoke, nav_smoke, pendulum_smoke
  env         the plant and its scenes: f1tenth (race tracks), nav (maps), pendulum;
              the evaluation's scenes: eval.scenes, eval.zero_shot_scenes
  solver      the fast MPC the policy warm-starts: cobyla, mppi, pendulum_mppi (default: the
              env's own: f1tenth cobyla, nav mppi, pendulum pendulum_mppi)
  solver/stop COBYLA's stop rule: cost_or_converge (default), cost, converge, near_target,
            stall, paper, quality, quality_and_cost (docs/stop_rules.md)
  expert      the expert MPC (data labels): cobyla, mppi, pendulum_mppi (default: the solver's name)
  ablation    which phases run: full, no_bc, no_rl, no_dagger, cost (the solver's own cost
              as the actor objective), self_supervised (cost objective, no BC, no DAgger)
  logger      the dashboard: csv (logs/<name>/dashboard.csv), tensorboard, wandb, none
  policy, loss, buffer, collector, bc, eval, data: one option each (their keys below;
              types and ranges: torchrl_warmstart/infra/config_schema.py)
  hydra/launcher (with -m): basic (one job after the other), joblib (local processes:
              hydra.launcher.n_jobs=2), local_jobs (submitit processes), slurm (a SLURM
              array), submitit_local, submitit_slurm (the plugin's own defaults)

  == Config (override any key: key=value) ==
  $CONFIG
  ${hydra.help.footer}
