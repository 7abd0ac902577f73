"""Part 2-3: one DIAYN step (rewards from the current discriminator on s', the discriminator's
update on the same s') and a small seeded learning check."""

import numpy as np
import torch

import rlcourse.envs.pointmass  # noqa: F401  (the grader builds PointMass envs: import before any child runs)
from autograder.api import StudentError, graded
from autograder.grader.artefacts import actor_policy, load_network
from autograder.grader.learning import LearningCheck, which_draw
from autograder.grader.served_pointmass import served_pointmass
from rlcourse.skills import Discriminator, evaluate_skills


def _forward(weights: list[np.ndarray], x: np.ndarray) -> np.ndarray:
    """The probe's discriminator Linear -> Tanh -> Linear, in numpy."""
    w1, b1, w2, b2 = weights
    return np.tanh(x @ w1.T + b1) @ w2.T + b2


def _log_softmax(z: np.ndarray) -> np.ndarray:
    m = z.max(-1, keepdims=True)
    return z - m - np.log(np.exp(z - m).sum(-1, keepdims=True))


def _reward(weights, states, skill, k):
    return _log_softmax(_forward(weights, states))[np.arange(len(skill)), skill] - np.log(1.0 / k)


def _sgd_step(weights, states, skill, lr):
    """Reference: one SGD step of the mean cross-entropy, with torch autograd on fresh tensors."""
    ps = [torch.tensor(w, dtype=torch.float64, requires_grad=True) for w in weights]
    x = torch.tensor(states, dtype=torch.float64)
    logits = torch.tanh(x @ ps[0].T + ps[1]) @ ps[2].T + ps[3]
    loss = torch.nn.functional.cross_entropy(logits, torch.tensor(skill))
    loss.backward()
    return [(p - lr * p.grad).detach().numpy() for p in ps]


def _case(sub, grade, seed, hook=False):
    try:
        return sub.probe("diayn_update_case", seed=seed, hook=hook)
    except StudentError as err:
        hint = ""
        if "shape" in str(err) or "size" in str(err):
            hint = (
                " (a shape mismatch in the discriminator usually means the one-hot z reached it: "
                "use discriminator_input on the observations)"
            )
        grade.fail(f"diayn_update raised: {err}{hint}")


@graded(points=4, visibility="visible")
def test_diayn_update_rewards(sub, grade):
    """diayn_update: the agent learns from log q(z|s') - log p(z) of the current discriminator"""
    out = _case(sub, grade, seed=0)
    k = 4
    b = out["batch"]
    skill = b["skill"].astype(int)
    s, s2 = b["obs"][:, :-k], b["next_obs"][:, :-k]
    grade.check(out["updates"] == 1, f"agent.update was called {out['updates']} times; call it once per batch")
    got = np.asarray(out["received"].get("reward", np.zeros(0)), dtype=np.float64).reshape(-1)
    grade.check(got.shape == skill.shape, f"the agent received a reward of shape {got.shape}, expected {skill.shape}")
    exp_before = _reward(out["before"], s2, skill, k)
    exp_after = _reward(out["after"], s2, skill, k)
    hint = ""
    if np.allclose(got, 100.0):
        hint = (
            ": the agent got the stored reward. Rewards must be recomputed with the current discriminator "
            "every time a batch is sampled (the one stored at collection time is stale)"
        )
    elif np.allclose(got, _reward(out["before"], s, skill, k), atol=1e-4):
        hint = ": the reward scored s (obs); DIAYN scores the state the action led to, s' (next_obs)"
    elif np.allclose(got, exp_before + np.log(1.0 / k), atol=1e-4):
        hint = ": the - log p(z) term is missing"
    ok = np.allclose(got, exp_before, atol=1e-4) or np.allclose(got, exp_after, atol=1e-4)
    grade.part(3, ok, f"the reward passed to agent.update is off{hint}")
    same = all(
        np.allclose(np.asarray(out["received"].get(key, np.nan), dtype=np.float64).reshape(b[key].shape), b[key])
        for key in ("obs", "action", "next_obs", "terminated")
    )
    grade.part(
        1,
        same,
        "the batch given to agent.update should keep obs, action, next_obs and terminated unchanged "
        "(only the reward is replaced)",
    )


@graded(points=3, visibility="visible")
def test_diayn_update_discriminator(sub, grade):
    """diayn_update: one optimizer step of the cross-entropy on the same next states s'"""
    out = _case(sub, grade, seed=1)
    k = 4
    b = out["batch"]
    skill = b["skill"].astype(int)
    s, s2 = b["obs"][:, :-k], b["next_obs"][:, :-k]
    expected = _sgd_step(out["before"], s2, skill, 0.5)
    on_s = _sgd_step(out["before"], s, skill, 0.5)
    moved = not all(np.allclose(a, c) for a, c in zip(out["after"], out["before"]))
    grade.check(moved, "the discriminator's weights did not change: call disc_optimizer.step() after backward()")
    ok = all(np.allclose(a, e, atol=1e-5) for a, e in zip(out["after"], expected))
    hint = ""
    if all(np.allclose(a, e, atol=1e-5) for a, e in zip(out["after"], on_s)):
        hint = (
            ": it was trained on s (obs) while the reward scores s' (next_obs); both must score the same state, "
            "or the reward is not the log-likelihood the discriminator maximises"
        )
    elif all(np.allclose(a, 2 * w - e, atol=1e-5) for a, w, e in zip(out["after"], out["before"], expected)):
        hint = ": the step went uphill (the loss's sign is flipped)"
    grade.part(2, ok, f"the discriminator's step is not one step on the mean cross-entropy of s'{hint}")
    info = out["info"]
    grade.part(
        1,
        {"disc_loss", "disc_accuracy", "pseudo_reward"} <= set(info)
        and np.isclose(info.get("pseudo_reward", np.nan), _reward(out["before"], s2, skill, k).mean(), atol=1e-4),
        "the returned dict needs disc_loss, disc_accuracy and pseudo_reward (the mean reward of the batch)",
    )


@graded(points=1, visibility="visible")
def test_diayn_update_reward_hook(sub, grade):
    """diayn_update: with a reward hook, the agent learns from reward_hook(batch, pseudo-reward)"""
    out = _case(sub, grade, seed=2, hook=True)
    k = 4
    b = out["batch"]
    skill = b["skill"].astype(int)
    got = np.asarray(out["received"].get("reward", np.zeros(0)), dtype=np.float64).reshape(-1)
    grade.check(got.shape == skill.shape, f"the agent received a reward of shape {got.shape}, expected {skill.shape}")
    s2 = b["next_obs"][:, :-k]
    want = [2 * _reward(w, s2, skill, k) + 1 for w in (out["before"], out["after"])]
    plain = _reward(out["before"], s2, skill, k)
    hint = ": the agent got the plain pseudo-reward; pass reward_hook(batch, reward) when a hook is given" if (
        np.allclose(got, plain, atol=1e-4)) else ""
    grade.check(any(np.allclose(got, w, atol=1e-4) for w in want),
                f"with reward_hook given, agent.update must receive reward_hook(batch, pseudo_reward){hint}")
    info = out["info"]
    grade.check(np.isclose(info.get("pseudo_reward", np.nan), plain.mean(), atol=1e-4),
                "info['pseudo_reward'] is the mean DIAYN reward, before the hook")


#: the grader's own evaluation seed: rollouts of the returned policy, never the student's
EVAL_SEED = 424_242


def diayn_metrics(grade, out) -> dict[str, float]:
    """The grader's rollouts of the returned policy (6 episodes per skill) in the point mass the run was
    served (``out["served"]``: the same secret map of actions and shift of positions), a fresh
    classifier on them, and the returned discriminator's accuracy on every state they visit after the
    start (what DIAYN's discriminator scores: the state an action led to)."""
    policy = actor_policy(grade, out, obs_dim=2 + 4, act_dim=2, hidden=(32, 32))
    disc = load_network(grade, Discriminator(2, 4, (32, 32)), out, "discriminator", "discriminator")
    served = out["served"]
    ev = evaluate_skills(policy, lambda: served.make_env(4), 4, episodes=6, seed=EVAL_SEED)
    states = np.concatenate([t[1:] for tz in ev["traces"] for t in tz])
    skills = np.concatenate([np.full(len(t) - 1, z) for z, tz in enumerate(ev["traces"]) for t in tz])
    with torch.no_grad():
        logits = disc(torch.as_tensor(states, dtype=torch.float32))
    if not torch.isfinite(logits).all():
        grade.fail("the returned discriminator gives non-finite logits on the grader's rollouts")
    return {"skill_accuracy": ev["skill_accuracy"], "spread": ev["mean_pairwise_final_distance"],
            "disc_accuracy": float((logits.argmax(-1).numpy() == skills).mean())}  # fmt: skip


DRAWS = 2
"""independent secret draws the check runs under, each a 1,500-step run graded on its worst draw: a guess of the
secret that earns points in one draw with chance p earns them in both with p ** 2 (DISC_MIN gives p for the
forgers measured: 0.067, so 0.0045), while the reference passed in every one of its draws (below)"""

CHECKS = {"diayn": LearningCheck("diayn_learning_run", {"num_skills": 4, "total_steps": 1500}, 123, diayn_metrics,
                                 served_pointmass(1500, episode_length=30, offset=1.0), draws=DRAWS,
                                 higher_is_better={"skill_accuracy": True, "disc_accuracy": True, "spread": True},
                                 earns_nothing=lambda m: not (m["skill_accuracy"] >= ACC_HALF
                                                              and m["disc_accuracy"] >= DISC_MIN))}

ACC_HALF = 0.6
"""held-out skill accuracy of the grader's fresh classifier for half the points, with DISC_MIN (chance is
0.25; an untrained policy scores 0.21-0.47 over 10 initialisations, so no points come without learning)"""
ACC_FULL = 0.7
"""held-out skill accuracy for full marks (with DISC_MIN and DIST_FULL). Reference over seeds 0-19 and 123,
each with its own secret draw, the grader's rollouts in the served point mass (``python -m
benchmarks.thresholds hw3_diayn``, ``benchmarks/results/thresholds_hw3_diayn.json``): [0.917, 1.000],
mean 0.988; the graded seed over 41 draws of the secret (what one correct submission meets in different
installations): [0.886, 1.000], mean 0.985. About 10 s of wall time per run in one process, beside another run."""
DISC_MIN = 0.6
"""accuracy of the returned discriminator on every state of the grader's rollouts after the start, for
any points. Reference, as above: [0.818, 0.994], mean 0.948; the graded seed over 41 secrets [0.750,
0.992], mean 0.951. The probe starts learning after 100 steps: after 500 (1,000 updates rather than
1,400) the graded seed's discriminator fell below 0.6 in 5 of 60 secret draws (0.475 at worst), so a
correct submission failed in some installations. Hand-written weights
with no learning (an actor that sends skill k in direction k, a discriminator of that direction) score
1.0 under the identity, which the secret never is, and 0.156 on average, 0.467 at most, over 300 draws
of the secret (rotation or reflection, and shift; ``python -m benchmarks.pointmass_forgers``,
``benchmarks/results/pointmass_forgers.json``); with the actions turned by 180 degrees, the centre of the
rotations drawn, they earn points in 6.7% of the 300 draws (a guess of the map, which no margin stops), so
in 0.067 ** 2 = 0.45% of the gradings, which take DRAWS = 2 independent draws (the benchmark's 300 draws graded
in pairs: 1 of 150). One speed per skill along one axis and a
discriminator of the distance from the start, which no rotation changes and the shift hides: 0.457 at
most over 300 draws (0.248 on average)."""
DIST_FULL = 0.6
"""mean pairwise distance of the skills' mean final positions for full marks (the arena is 2 wide).
Reference, as above: [1.34, 1.88], mean 1.67; the graded seed over 41 secrets [1.35, 1.99], mean 1.63."""


@graded(points=4, visibility="hidden", timeout=60 + 60 * DRAWS)
def test_diayn_learns_distinct_skills(sub, grade):
    """DIAYN on PointMass (4 skills, 1500 steps): the skills are distinct, and your discriminator tells them apart

    Your train() runs in the sandbox, but its steps are the grader's: the environment make_env builds
    steps the grader's point mass, which moves the point by a secret rotation or reflection of your
    actions and shows its position under a secret shift, so only what your code learns from the steps
    counts. Networks from a run that did not take its 1500 steps there earn nothing. train() hands
    back the policy's and the discriminator's weights; the grader rolls the policy out itself (6
    episodes per skill, its own seeds) in the same environment, trains a fresh classifier on half of
    the episodes, and scores your discriminator on every state the rollouts visit. It does so DRAWS
    times, each run under its own secret, and grades the worst run. Thresholds: ACC_HALF, ACC_FULL,
    DISC_MIN and DIST_FULL below, with the reference's spread.
    """
    m = CHECKS["diayn"].run(sub, grade)
    acc, disc, dist = m["skill_accuracy"], m["disc_accuracy"], m["spread"]
    worst = which_draw(m)
    grade.part(
        2,
        acc >= ACC_HALF and disc >= DISC_MIN,
        f"held-out accuracy {acc:.2f} of a fresh classifier (want >= {ACC_HALF}; chance is 0.25) and accuracy "
        f"{disc:.2f} of your discriminator on the grader's rollouts (want >= {DISC_MIN}){worst}: the skills are not "
        "distinguishable, or your discriminator does not tell them apart. Check the pseudo-reward's sign, that "
        "it is recomputed for every batch, and that the discriminator trains on the states it scores",
    )
    grade.part(
        2,
        acc >= ACC_FULL and disc >= DISC_MIN and dist >= DIST_FULL,
        f"held-out accuracy {acc:.2f} (want >= {ACC_FULL}), your discriminator's accuracy {disc:.2f} (want >= "
        f"{DISC_MIN}) and final-position spread {dist:.2f} (want >= {DIST_FULL}){worst}: the skills separate too "
        "little",
    )
