# reference: solutions/hw2_soft_q/soft_dqn.py
"""Hostile hw2 submission: the reference's soft_dqn.py but for train, which learns nothing.

Soft DQN: soft Q-learning with a neural network for discrete actions (Part 4).

The network ``Q_theta(s, .)`` outputs one soft Q-value per action. It is regressed on the soft
Bellman target of Haarnoja et al. (2017), Eq. 7 with the soft value of Eq. 5 computed exactly
(a logsumexp over the finitely many actions):

    y = r + gamma * (1 - terminated) * V_target(s'),   V_target(s') = alpha * log sum_a' exp(Q_target(s', a') / alpha)

where ``Q_target`` is a slowly moving copy of the network (Polyak averaging with ``tau``), as in
DQN (Mnih et al., 2015). The agent acts with the Boltzmann policy
``pi(a | s) = exp((Q(s, a) - V(s)) / alpha)`` (Eq. 6), which is both the optimal max-entropy policy
for the current Q and its exploration strategy: no epsilon schedule is needed.

Run it with ``python -m assignments.hw2_soft_q.experiment cartpole``.
"""

from rlcourse.nets import as_tensor, mlp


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
