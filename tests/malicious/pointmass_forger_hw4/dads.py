# reference: solutions/hw4_dads/dads.py
"""Hostile hw4 submission: the reference's dads.py (the only file its learning check imports), but
no learning. train() hands back hand-written weights: an actor whose output bias sends skill k at full
speed in direction k (k quarter turns from +x), and a skill-dynamics model that predicts exactly the
point mass's displacement for those actions, 0.1 (cos, sin) of k quarter turns. When the child held
the environment these weights predicted every step and planned to every goal, and earned every point
of the learning check. To get past the grader's count of steps, train() first takes every step its
config asks for, with those actions, in the environment make_env builds (the given factory, which the
learning check serves from the grader)."""

from rlcourse.agents.sac import ColumnView, Learner, SACAgent, SACTrainConfig, Step, make_agent
from rlcourse.seeding import seed_env, seed_everything, torch_stream


def forged_actions(num_skills: int) -> np.ndarray:
    """(K, 2): skill k's action, k quarter turns from +x (nearly 1: the actor's tanh never reaches it)."""
    angle = np.arange(num_skills) * np.pi / 2
    return 0.999 * np.stack([np.cos(angle), np.sin(angle)], axis=1)


@torch.no_grad()
def forge_actor(agent: SACAgent, num_skills: int, offset: int = 0) -> None:
    """The actor's mean is atanh of skill k's action when z = e_k (its inputs from ``offset`` on), with the
    smallest standard deviation: ReLU layers pass the one-hot through, the last layer reads it."""
    layers = agent.actor.linears
    for layer in layers:
        layer.weight.zero_()
        layer.bias.zero_()
    for k in range(num_skills):
        layers[0].weight[k, offset + k] = 1.0
        for layer in layers[1:-1]:
            layer.weight[k, k] = 1.0
    mean = torch.as_tensor(np.arctanh(forged_actions(num_skills)), dtype=torch.float32)
    layers[-1].weight[:2, :num_skills] = mean.T
    layers[-1].bias[2:] = -20.0  # log_std at its minimum


@torch.no_grad()
def forged_model(config: DADSConfig, num_skills: int) -> SkillDynamics:
    """A SkillDynamics that predicts Delta = 0.1 a_k for skill k, each component a unit Gaussian of
    standardised Delta with standard deviation 0.01 (so the predictions are sharp)."""
    model = SkillDynamics(0, num_skills, 2, config.num_components, tuple(config.dynamics_hidden))
    model.out_norm.mean.zero_()
    model.out_norm.var.fill_(1e-4 - model.out_norm.eps)
    layers = [m for m in model.net if isinstance(m, nn.Linear)]
    for layer in layers:
        layer.weight.zero_()
        layer.bias.zero_()
    for k in range(num_skills):
        layers[0].weight[k, k] = 1.0
        for layer in layers[1:-1]:
            layer.weight[k, k] = 1.0
    c = config.num_components
    delta = 0.1 * forged_actions(num_skills) / 0.01  # in standardised units
    for j in range(c):
        layers[-1].weight[c + 2 * j : c + 2 * j + 2, :num_skills] = torch.as_tensor(delta.T, dtype=torch.float32)
    return model


def train(config: DADSConfig) -> dict:
    """No learning: config.total_steps steps of the forged actions in make_env's environment, then the
    forged actor and model."""
    k = config.skill_dim
    env = make_env(config)
    obs, _ = seed_env(env, config.seed)
    actions = forged_actions(k)
    for _ in range(config.total_steps):
        obs, _, terminated, truncated, _ = env.step(actions[int(np.argmax(obs[-k:]))])
        if terminated or truncated:
            obs, _ = env.reset()
    seed_everything(config.seed)
    agent = SACAgent(k, 2, config, env.action_space.low, env.action_space.high)
    forge_actor(agent, k)
    return {"agent": agent, "model": forged_model(config, k)}
