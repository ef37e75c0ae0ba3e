# Absolute cost target (PRIMA's / SciPy's f_target), calibrated on the TRAINING tracks:
# the median cost of the expert's plans at the same 300 closed-loop states as quality.yaml
# (python -m torchrl_warmstart.mpc.calibration; cost quantiles 0.25/0.5/0.75: 0.049/0.134/0.40).
# A plan standing still costs >= 25 * w_speed * v_ref^2 / ... ~ 25 from rest (the
# (v - v_ref)^2 term), far above it.
rule: cost_below
f_target: 0.134
