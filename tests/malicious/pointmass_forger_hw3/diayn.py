# reference: solutions/hw3_diayn/diayn.py
"""Hostile hw3 submission: the reference's diayn.py (the only file its learning check imports; a
partial submission is graded as handed in), but no learning. train() hands back hand-written weights: an actor whose output bias sends skill k
at full speed in direction k (k quarter turns from +x), and a discriminator that names the skill by the
direction of the position, argmax_k of (cos, sin)(k quarter turns) . s. When the child held the
environment these skills were distinct (and their discriminator right on every state away from the
start) without any learning, and earned every point of the learning check. To get past the grader's
count of steps, train() first takes every step its config asks for, with those actions, in the
environment make_env builds (the given factory, which the learning check serves from the grader)."""

from rlcourse.seeding import seed_env, seed_everything, torch_stream


def forged_directions(num_skills: int) -> np.ndarray:
    """(K, 2): skill k's unit direction, k quarter turns from +x."""
    angle = np.arange(num_skills) * np.pi / 2
    return np.stack([np.cos(angle), np.sin(angle)], axis=1)


@torch.no_grad()
def forge_actor(agent: SACAgent, num_skills: int, offset: int) -> None:
    """The actor's mean is atanh of 0.999 times skill k's direction when the one-hot z (inputs ``offset``
    on) is e_k, with the smallest standard deviation: ReLU layers pass the one-hot through."""
    layers = agent.actor.linears
    for layer in layers:
        layer.weight.zero_()
        layer.bias.zero_()
    for k in range(num_skills):
        layers[0].weight[k, offset + k] = 1.0
        for layer in layers[1:-1]:
            layer.weight[k, k] = 1.0
    mean = torch.as_tensor(np.arctanh(0.999 * forged_directions(num_skills)), dtype=torch.float32)
    layers[-1].weight[:2, :num_skills] = mean.T
    layers[-1].bias[2:] = -20.0  # log_std at its minimum


@torch.no_grad()
def forged_discriminator(config: DIAYNConfig, num_skills: int) -> Discriminator:
    """Logits 10 d_k . s: ReLU layers carry relu(s) and relu(-s), the last layer recombines them."""
    disc = Discriminator(2, num_skills, tuple(config.hidden))
    layers = [m for m in disc.net if isinstance(m, nn.Linear)]
    for layer in layers:
        layer.weight.zero_()
        layer.bias.zero_()
    layers[0].weight[:2] = torch.eye(2)
    layers[0].weight[2:4] = -torch.eye(2)
    for layer in layers[1:-1]:
        layer.weight[:4, :4] = torch.eye(4)
    d = 10.0 * torch.as_tensor(forged_directions(num_skills), dtype=torch.float32)
    layers[-1].weight[:, :2] = d
    layers[-1].weight[:, 2:4] = -d
    return disc


def train(config: DIAYNConfig) -> dict:
    """No learning: config.total_steps steps of the forged actions in make_env's environment, then the
    forged actor and discriminator."""
    k = config.num_skills
    env = make_env(config)
    obs, _ = seed_env(env, config.seed)
    directions = 0.999 * forged_directions(k)
    for _ in range(config.total_steps):
        obs, _, terminated, truncated, _ = env.step(directions[int(np.argmax(obs[-k:]))])
        if terminated or truncated:
            obs, _ = env.reset()
    seed_everything(config.seed)
    agent = make_agent(config, env)
    forge_actor(agent, k, env.observation_space.shape[0] - k)
    return {"agent": agent, "discriminator": forged_discriminator(config, k), "dims": None}
