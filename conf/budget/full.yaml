# The paper's scale (about 1 h on a 2-core CPU, estimated)
name: full
overrides:
  f1_cobyla: ["eval.caps=[100,200]"]
  nav_mppi: [expert.num_samples=2000, expert.iterations=10, data.num_pairs=10000,
             collector.total_frames=10000, collector.critic_warmup_frames=2000]
