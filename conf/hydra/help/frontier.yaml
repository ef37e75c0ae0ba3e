# `python -m torchrl_warmstart.frontier --help` (tests/test_help.py checks it)
app_name: torchrl_warmstart.frontier
header: |
  python -m torchrl_warmstart.frontier: the effort-quality frontier of each warm start on
  the race tracks: closed-loop laps at a ladder of evaluation caps (time per step, mean
  |xte|, laps), and an open-loop anytime profile (best cost after k evaluations / a
  long expert solve) on fixed states of the zero-shot tracks. Writes frontier.json,
  frontier_closed_loop.csv, frontier_anytime.csv and frontier.png into output_dir.

  Examples:
    python -m torchrl_warmstart.frontier warmstart=all warmstart.checkpoint=pretrained:f1_cobyla
    python -m torchrl_warmstart.frontier "scenes=[Nuerburgring]" "caps=[10,100]" anytime.states_per_track=5   # zeros vs previous, quick
footer: |
  Hydra's own flags: --hydra-help. More: docs/guide.md "The effort-quality frontier".
template: |
  ${hydra.help.header}
  == Config groups (group=option) ==
  env         the race-track plant: f1tenth
  solver      the MPC: cobyla
  solver/stop COBYLA's stop rule: cost_or_converge (default), cost, converge, near_target,
            stall, paper, quality, quality_and_cost (docs/stop_rules.md)
  warmstart   the starts compared: classical (zeros, previous), all (+ learned: needs
              warmstart.checkpoint=PATH or pretrained:NAME)

  == Config (override any key: key=value) ==
  $CONFIG
  ${hydra.help.footer}
