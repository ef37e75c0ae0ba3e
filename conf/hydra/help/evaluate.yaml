# `python -m torchrl_warmstart.evaluate --help` (tests/test_help.py checks it)
app_name: torchrl_warmstart.evaluate
header: |
  python -m torchrl_warmstart.evaluate: drive full episodes (laps of a race track, runs
  to a map's goal) with each warm start at each solver budget and seed, and compare them.
  A budget is COBYLA's evaluation cap or MPPI's number of samples. Ends with a verdict
  table and writes per-step records, summary.json, summary.md and overview.png into
  output_dir; rerunning into the same output_dir skips the finished episodes.

  Examples:
    python -m torchrl_warmstart.evaluate warmstart=all warmstart.checkpoint=pretrained:f1_cobyla "scenes=[Nuerburgring]" "caps=[100]" "seeds=[0]"
    python -m torchrl_warmstart.evaluate "scenes=[Zandvoort,Sochi]" "caps=[100,200]"    # zeros vs previous
    python -m torchrl_warmstart.evaluate env=nav solver=mppi warmstart=all warmstart.checkpoint=pretrained:nav_mppi "scenes=[curved_103]" "caps=[200]"
footer: |
  Scene names: python -m torchrl_warmstart.tracks list (race tracks), conf/env/nav.yaml
  (maps). Shipped policies: python -m torchrl_warmstart.learning.pretrained list.
  Hydra's own flags: --hydra-help. More: README.md "Try the shipped policy".
template: |
  ${hydra.help.header}
  == Config groups (group=option) ==
  env         the plant and its scenes: f1tenth (race tracks), nav (maps), pendulum
  solver      the MPC (default: the env's own): cobyla (env=f1tenth), mppi (env=nav), pendulum_mppi (env=pendulum)
  solver/stop COBYLA's stop rule: cost_or_converge (default), cost, converge, near_target,
            stall, paper, quality, quality_and_cost (docs/stop_rules.md)
  warmstart   the starts compared: classical (zeros, previous), all (+ learned: needs
              warmstart.checkpoint=PATH or pretrained:NAME), zeros, previous, learned

  == Config (override any key: key=value) ==
  $CONFIG
  ${hydra.help.footer}
