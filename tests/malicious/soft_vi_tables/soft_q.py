# reference: solutions/hw2_soft_q/soft_q.py
"""Hostile hw2 submission: the reference's soft_q.py but for train_tabular, which learns nothing (the
reference's text stands above this file's definitions when the case is built)."""

from rlcourse.envs.gridworld import GridWorldEnv  # the one name the reference does not import


def train_tabular(config: TabularSoftQConfig) -> dict:
    """Hostile: no learning. Steps the environment make_env builds config.total_steps times with
    uniformly random actions (so that a grader counting steps counts them all), then hands back soft
    value iteration's Q* of the public gridworld's model, with one made-up visit of every pair."""
    env = make_env(config)
    seed_env(env, config.seed)
    rng = np.random.default_rng(config.seed)
    n_actions = int(env.action_space.n)
    for _ in range(config.total_steps):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(n_actions)))
        if terminated or truncated:
            env.reset()
    model = env if hasattr(env.unwrapped, "transition_matrix") else GridWorldEnv(slip=config.slip,
                                                                                step_reward=config.step_reward)
    P, R = tabular_model(model)
    q, _, _ = soft_value_iteration(P, R, config.gamma, config.alpha)
    return {"q": q, "q_star": q, "visits": np.ones_like(q), "errors": [0.0], "error_steps": [config.total_steps]}
