"""Trusted drivers that run inside the sandbox around the student's hw7 code.

They build tensors, the given networks and configs, call the submission and return plain data:
numbers, arrays and the learned weights (``{name: array}`` from a ``state_dict``). No expected
values live here, and no learning check trusts a number computed here: the graded tests rebuild
the networks from the returned weights and evaluate them with their own model of the grid. The
learning check's grid lives in the grader: its probe hands ``features.train`` a proxy of the batch
whose every reset and step is one round trip there, commits the phase-1 networks, and gets the
model for the skills from the grader.
"""

from __future__ import annotations

import numpy as np
import torch
import wire
from probing import call_torch, submission, submission_function, to_numpy
from served_batch import ServedBatch
from torch import nn

__all__ = ["call_torch"]


def _weights(module: nn.Module) -> dict[str, np.ndarray]:
    return {k: v.detach().double().numpy().copy() for k, v in module.state_dict().items()}


def _seeded_mlp(seed: int, sizes: list[int]) -> nn.Sequential:
    torch.manual_seed(seed)
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers[:-1]).double()


def factored_value_case(seed: int, batch: int = 6, dim: int = 5) -> dict:
    """``factored_value`` with a seeded two-layer head on random psi and task embeddings."""
    g = torch.Generator().manual_seed(seed)
    head = _seeded_mlp(seed, [dim, 7, 1])
    psi = torch.randn(batch, dim, generator=g, dtype=torch.float64)
    w = torch.randn(batch, dim, generator=g, dtype=torch.float64)
    out = submission_function("features.factored_value")(psi, w, head)
    return {"psi": to_numpy(psi), "w": to_numpy(w), "head": _weights(head), "value": to_numpy(out)}


def _value_net(seed: int, obs_dim: int, n_tasks: int, embed: int):
    f = submission("features")
    torch.manual_seed(seed)
    return f.FactoredValue(obs_dim, n_tasks, embed, (12,), (6,)).double()


def policy_evaluation_case(seed: int, batch: int = 10, gamma: float = 0.9) -> dict:
    """One ``policy_evaluation_loss`` on a seeded small ``FactoredValue``: the loss and every gradient."""
    g = torch.Generator().manual_seed(seed + 1)
    obs_dim, n_tasks, embed = 5, 3, 4
    net = _value_net(seed, obs_dim, n_tasks, embed)
    obs = torch.randn(batch, obs_dim, generator=g, dtype=torch.float64)
    nxt = torch.randn(batch, obs_dim, generator=g, dtype=torch.float64)
    task = torch.randint(n_tasks, (batch,), generator=g)
    reward = torch.rand(batch, generator=g, dtype=torch.float64)
    term = (torch.rand(batch, generator=g) < 0.3).double()
    trunc = ((torch.rand(batch, generator=g) < 0.3).double()) * (1 - term)
    before = _weights(net)
    loss = submission_function("features.policy_evaluation_loss")(net, obs, task, reward, nxt, term, trunc, gamma)
    loss.backward()
    grads = {k: (p.grad.double().numpy().copy() if p.grad is not None else np.zeros(tuple(p.shape)))
             for k, p in net.named_parameters()}
    return {
        "weights": before, "grads": grads, "loss": float(loss),
        "batch": {"obs": to_numpy(obs), "next_obs": to_numpy(nxt), "task": to_numpy(task), "reward": to_numpy(reward),
                  "terminated": to_numpy(term), "truncated": to_numpy(trunc)},
        "dims": [obs_dim, n_tasks, embed],
    }  # fmt: skip


def distillation_case(seed: int, batch: int = 8, l1: float = 0.05) -> dict:
    """``distillation_loss`` on seeded networks, then one AdamW step over *all* parameters (psi included).

    Returns the loss, the weights, and psi's weights after the step.
    """
    f = submission("features")
    g = torch.Generator().manual_seed(seed + 7)
    obs_dim, embed, bottleneck = 6, 5, 3
    torch.manual_seed(seed)
    distilled = f.Distilled(obs_dim, embed, bottleneck, (9,)).double()
    psi = _seeded_mlp(seed + 3, [obs_dim, 10, embed])
    obs = torch.randn(batch, obs_dim, generator=g, dtype=torch.float64)
    d_before, p_before = _weights(distilled), _weights(psi)
    opt = torch.optim.AdamW([*distilled.parameters(), *psi.parameters()], lr=0.1, weight_decay=0.1)
    loss = submission_function("features.distillation_loss")(distilled, psi, obs, l1)
    opt.zero_grad()
    loss.backward()
    psi_grad = any(p.grad is not None and bool(p.grad.abs().sum() > 0) for p in psi.parameters())
    opt.step()
    return {"obs": to_numpy(obs), "distilled": d_before, "psi": p_before, "psi_after": _weights(psi),
            "distilled_after": _weights(distilled), "loss": float(loss), "psi_grad": psi_grad, "l1": l1}


def discriminator_features_case(seed: int) -> dict:
    """``discriminator_features`` with a seeded encoder (DIVRS) and without one (DIAYN)."""
    g = torch.Generator().manual_seed(seed)
    enc = _seeded_mlp(seed, [7, 6, 3])
    x = torch.randn(5, 7, generator=g, dtype=torch.float64, requires_grad=True)
    before = _weights(enc)
    out = submission_function("skills.discriminator_features")(x, enc)
    raw = submission_function("skills.discriminator_features")(x, None)
    return {
        "x": to_numpy(x), "encoder": before, "divrs": to_numpy(out), "diayn": to_numpy(raw),
        "divrs_requires_grad": bool(getattr(out, "requires_grad", True)),
        "diayn_requires_grad": bool(getattr(raw, "requires_grad", True)),
        "encoder_after": _weights(enc),
    }  # fmt: skip


def mean_update(means: np.ndarray, features: np.ndarray, skill: np.ndarray, lr: float, weights=None) -> np.ndarray:
    """``forward_mi_mean_update`` with float64 tensors; also checks that ``means`` was left as it was."""
    m = torch.as_tensor(means, dtype=torch.float64)
    keep = m.clone()
    w = None if weights is None else torch.as_tensor(weights, dtype=torch.float64)
    out = submission_function("skills.forward_mi_mean_update")(m, torch.as_tensor(features, dtype=torch.float64),
                                               torch.as_tensor(skill, dtype=torch.int64), lr, w)
    return {"new": to_numpy(out), "untouched": bool(torch.equal(m, keep))}


def skills_keep_features_frozen(seed: int, iterations: int = 2) -> dict:
    """A short exact DIVRS skill run on a seeded (untrained) encoder of the given architecture.

    Returns the encoder's weights before and after, whether any of them got a gradient, and the
    shape of the weights of the discriminator's first layer.
    """
    f, s = submission("features"), submission("skills")
    from rlcourse.envs.shadow_grid import feature_dim

    torch.manual_seed(seed)
    distilled = f.Distilled(feature_dim(3), 8, 4, (16,))
    before = _weights(distilled.encoder)
    cfg = s.SkillConfig(seed=seed, num_skills=3, episode_length=4, iterations=iterations, disc_steps=3)
    out = s.train(cfg, distilled.encoder)
    grads = any(p.grad is not None for p in distilled.encoder.parameters())
    disc = out["discriminator"]
    first = next(iter(_weights(disc).values())) if isinstance(disc, nn.Module) else np.zeros((0, 0))
    return {"before": before, "after": _weights(distilled.encoder), "grads": grads, "first_layer": first.shape}


GRADING_FEATURES = {"total_steps": 256_000, "distill_steps": 400}
"""The phase-1 and distillation budget of the learning check (the defaults are 512,000 steps and 800)."""


class ServedShadowGridBatch(ServedBatch):
    """``ShadowGridBatch``'s interface (what the given ``features.train`` uses) over the grader's batch.

    Every :meth:`reset` and :meth:`step` is one round trip to the grader, which steps the real batch
    (``served_batch.ServedBatch``); states are the ids the grader shows (a secret numbering), and
    :meth:`observation_table` is the input of every id with the grader's secret order of the columns.
    """

    num_actions = 5

    def __init__(self, config):
        n, n_tasks, episode_length, levels, steps = np.frombuffer(wire.exchange(b"H"), dtype="<i4").tolist()
        want = config.total_steps // config.num_envs + config.distill_steps
        asked = (int(config.num_envs), len(config.goals) // 2, int(config.episode_length), int(config.levels), want)
        if asked != (n, n_tasks, episode_length, levels, steps):
            raise ValueError(f"the grader serves {n} environments of {n_tasks} tasks, episodes of {episode_length} "
                             f"steps, {levels} shadow levels and {steps} batched steps, and train() asked for "
                             f"{asked}: build the batch from the config train() was given")
        super().__init__(n)
        self.n_tasks, self.levels, self.episode_length = n_tasks, levels, episode_length

    def observation_table(self) -> np.ndarray:
        width = 14 + 4 * self.levels
        return np.frombuffer(wire.exchange(b"F"), dtype=np.uint8).reshape(-1, width).astype(np.float32)


def _served_task_batch(config, rng=None):
    """``make_task_batch`` over the grader's batch: environment ``j`` runs task ``j % n_tasks``, as given."""
    env = ServedShadowGridBatch(config)
    return env, np.arange(env.n) % env.n_tasks


def _served_grid_model(levels: int):
    """``skills.grid_model`` from the grader: its features and next states under a fresh secret numbering."""
    answer = wire.exchange(b"M")
    n_s, n_a, width, start = np.frombuffer(answer, dtype="<i4", count=4).tolist()
    nxt = np.frombuffer(answer, dtype="<i2", count=n_s * n_a, offset=16).reshape(n_s, n_a).astype(np.int64)
    feats = np.frombuffer(answer, dtype=np.uint8, count=n_s * width, offset=16 + 2 * n_s * n_a)
    return feats.reshape(n_s, width).astype(np.float32), nxt, int(start)


def _commit(value_net: nn.Module, distilled: nn.Module) -> None:
    """Hand the phase-1 networks to the grader, which grades these and releases the model only then."""
    nets = {"value_net": _weights(value_net), "distilled": _weights(distilled)}
    wire.exchange(b"C" + wire.dumps(wire.encode(nets)).encode("utf-8"))


def learn_pipeline(seed: int, num_skills: int = 4, iterations: int = 15) -> dict:
    """The DIVRS pipeline with the student's functions at the grading budget: phase 1 and distillation
    in the grader's batch (``ServedShadowGridBatch`` where ``features.train`` calls
    ``make_task_batch``), the networks committed to the grader, then exact skills on psi_bar (DIVRS)
    and on raw observations (DIAYN) with the model the grader hands out (where ``skills.train`` calls
    ``grid_model``).

    Returns each method's discriminator weights (the grader holds the committed networks).
    """
    f, s = submission("features"), submission("skills")
    fcfg = f.FeatureConfig(seed=seed, **GRADING_FEATURES)
    given = f.make_task_batch
    f.make_task_batch = _served_task_batch
    try:
        feat = f.train(fcfg)
    finally:
        f.make_task_batch = given
    _commit(feat["value_net"], feat["distilled"])
    scfg = s.SkillConfig(seed=seed, num_skills=num_skills, iterations=iterations)
    out = {}
    given = s.grid_model
    s.grid_model = _served_grid_model
    try:
        for method, enc in (("divrs", feat["distilled"].encoder), ("diayn", None)):
            disc = s.train(scfg, enc)["discriminator"]
            out[method] = _weights(disc) if isinstance(disc, nn.Module) else {"means": to_numpy(disc)}
    finally:
        s.grid_model = given
    return out
