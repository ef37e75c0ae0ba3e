# The default reproduction budget: fits a 2-core CPU (docs/guide.md "Reproducing the paper")
name: default
overrides:
  f1_cobyla: ["eval.caps=[100,200]"]
  nav_mppi: []
