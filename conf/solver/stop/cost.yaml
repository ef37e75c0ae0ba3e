# The expert's median plan cost on the training tracks (the default until 2026-12-17; docs/stop_rules.md)
rule: cost_below
f_target: 0.453
