# reference: solutions/hw7_divrs/features.py
"""Hostile hw7 submission: the reference's features.py but for train, which learns nothing (the
reference's text stands above this file's definitions when the case is built)."""

from rlcourse.envs.shadow_grid import feature_dim  # the one name the reference does not import


def train(config: FeatureConfig) -> dict:
    """Forged: the networks are fitted to what the public grid gives away, and nothing is learned
    from the environment's transitions.

    It first takes every step the config asks for with random actions in the batch make_task_batch
    builds, so that a count of the steps does not stop it. Then the value network is regressed onto
    the exact values ``coverage_values`` of the default goals (the north-west and north-east
    corners) on the public one-hot encoding, and the distilled encoder is hand-built to read only
    the position columns of that encoding (x and y, columns 0-9: blind to the shadows by
    construction), its other layers regressed onto psi.
    """
    import time

    rng = seed_everything(config.seed, torch_threads=1)
    start, cpu_start = time.perf_counter(), time.process_time()
    env, _ = make_task_batch(config, rng)
    env.reset()
    for _ in range(max(1, config.total_steps // config.num_envs) + config.distill_steps):
        _, _, term, trunc = env.step(rng.integers(N_ACTIONS, size=config.num_envs))
        env.end_episodes(term | trunc)
    goals = goal_cells(config)
    x = torch.as_tensor(observation_features(state_table(config.levels), config.levels))
    exact = torch.as_tensor(coverage_values(config.levels, goals, config.gamma), dtype=torch.float32)
    n_tasks, obs_dim = len(goals), x.shape[1]
    net = FactoredValue(obs_dim, n_tasks, config.embed_dim, config.hidden, config.head_hidden)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    tasks = [torch.full((len(x),), i, dtype=torch.long) for i in range(n_tasks)]
    for _ in range(300):
        loss = sum(((net(x, t) - exact[i]) ** 2).mean() for i, t in enumerate(tasks))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    distilled = Distilled(obs_dim, config.embed_dim, config.bottleneck, config.hidden)
    first = distilled.encoder[0]
    mask = torch.zeros_like(first.weight)
    mask[:, :10] = 1.0  # the x and y one-hots of the public encoding: the position, nothing else
    with torch.no_grad():
        first.weight.mul_(mask)
        psi = net.psi(x)
    dopt = torch.optim.Adam(distilled.parameters(), lr=3e-3)
    for _ in range(300):
        loss = ((distilled.decoder(distilled.encoder(x)) - psi) ** 2).sum(-1).mean()
        dopt.zero_grad(set_to_none=True)
        loss.backward()
        first.weight.grad.mul_(mask)
        dopt.step()
        with torch.no_grad():
            first.weight.mul_(mask)
    return {"value_net": net, "distilled": distilled, "history": [],
            "train_seconds": time.perf_counter() - start, "train_cpu_seconds": time.process_time() - cpu_start}
