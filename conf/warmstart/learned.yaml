# A trained warm-start policy: warmstart.checkpoint=runs/<exp>/<ablation>/seed<N>/policy.pt,
# or a shipped one: warmstart.checkpoint=pretrained:f1_cobyla | pretrained:nav_mppi
# (assets/policies/<name>/: policy.pt and its card.json; `python -m
# torchrl_warmstart.learning.pretrained list` lists them).
methods: [learned]
checkpoint: ???
