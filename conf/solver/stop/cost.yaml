# The default stop rule: the expert's median plan cost on the training tracks (docs/stop_rules.md)
rule: cost_below
f_target: 0.453
