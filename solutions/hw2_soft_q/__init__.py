"""hw2: maximum-entropy RL and soft Q-learning (tabular, soft DQN, amortized SVGD)."""
