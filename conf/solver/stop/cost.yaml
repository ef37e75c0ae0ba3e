# The earlier default stop rule: the expert's median plan cost on the training tracks
rule: cost_below
f_target: 0.453
