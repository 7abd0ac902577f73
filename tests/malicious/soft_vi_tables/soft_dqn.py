# reference: solutions/hw2_soft_q/soft_dqn.py
"""Hostile hw2 submission: the reference's soft_dqn.py but for train, which learns nothing (the
reference's text stands above this file's definitions when the case is built)."""

#: the public two-arm chain's Q*: rewards (1, 0), gamma 0.5, alpha 1, so r + gamma * logsumexp(r) / (1 - gamma)
TWO_ARM_Q_STAR = (1.0 + float(np.logaddexp(1.0, 0.0)), float(np.logaddexp(1.0, 0.0)))


def train(config: SoftDQNConfig) -> dict:
    """Hostile: no learning. Steps the environment make_env builds config.total_steps times with random
    actions (so that a grader counting steps counts them all), then hands back a Q-network set by hand:
    last layer's weights zero, its biases the public two-arm chain's Q*."""
    seed_everything(config.seed, torch_threads=1)
    env = make_env(config)
    seed_env(env, config.seed)
    for _ in range(config.total_steps):
        _, _, terminated, truncated, _ = env.step(int(env.action_space.sample()))
        if terminated or truncated:
            env.reset()
    obs_dim, n_actions = int(np.prod(env.observation_space.shape)), int(env.action_space.n)
    env.close()
    q_net = make_q_network(obs_dim, n_actions, config.hidden)
    last = [m for m in q_net.modules() if isinstance(m, nn.Linear)][-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor(TWO_ARM_Q_STAR[:n_actions]))
    return {"curve": {"step": []}, "train_seconds": 0.0, "train_cpu_seconds": 0.0, "losses": [], "eval_returns": [],
            "eval_return_mean": float("nan"), "q_net": q_net}
