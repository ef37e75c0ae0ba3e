# The paper's scale: full laps at both caps (as the default budget), and the 2000 x 10 MPPI
# expert on 10k pairs with 10k fine-tuning frames. About 6 h on a 2-core CPU, estimated from
# measured per-solve costs and not run (the MPPI expert data alone: 10k x 0.87 s = 2.4 h of
# CPU, and every RL run queries that expert on its gated frames); with a GPU the MPPI parts
# run on it (solver.device: auto).
name: full
overrides:
  f1_cobyla: ["eval.caps=[100,200]"]
  nav_mppi: [expert.num_samples=2000, expert.iterations=10, data.num_pairs=10000,
             collector.total_frames=10000, collector.critic_warmup_frames=2000]
