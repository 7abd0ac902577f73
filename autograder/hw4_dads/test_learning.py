"""Part 6: a small seeded learning check of the whole method, evaluated by the grader.

Your ``train`` runs in the sandbox (K = 4 discrete skills, 3,000 steps on the 20-wide PointMass),
but its steps are the grader's: the environment ``make_env`` builds steps the grader's point mass,
which moves the point by a secret rotation or reflection of your actions, so which action moves
where must be learned from the steps (``autograder/grader/served_pointmass.py``); networks from a
run that did not take its 3,000 steps there earn nothing. ``train`` hands back only two sets of
weights: the skill-dynamics model's and the actor's. The grader rebuilds both from the given code
(``SkillDynamics``, ``PolicyView``) and rlcourse's actor, rolls the policy out itself with its own
seeds in the same environment, and measures two things:

- the **held-out DADS reward**: the exact-marginal reward log q(Delta|z) - log (1/K) sum_j q(Delta|z_j)
  of the returned model on the grader's fresh rollouts (its own mixture density; at most
  log 4 = 1.39, 0 for skills the model cannot tell apart);
- **planning with the returned model**: every 5 steps the grader simulates each skill in the
  model, executes the best one towards a goal, and scores the paper's normalised distance
  (1 for standing still; random skills score about 1.1).

Thresholds: the constants below, with the reference's spread measured by
``python -m benchmarks.thresholds hw4_dads --seeds 0-19`` (which runs these same measurements).
"""

from __future__ import annotations

import numpy as np
import torch

import rlcourse.envs.pointmass  # noqa: F401  (the grader builds PointMass envs: import before any child runs)
from assignments.hw4_dads.dads import PolicyView, SkillDynamics
from autograder.api import Grade, graded
from autograder.grader.artefacts import actor_policy, load_network
from autograder.grader.learning import LearningCheck, which_draw
from autograder.grader.served_pointmass import served_pointmass
from autograder.hw4_dads import references as ref
from rlcourse.skills import rollout_skills

K = 4
HIDDEN, DYNAMICS_HIDDEN = (64, 64), (32, 32)
SMALL = {"num_skills": K, "total_steps": 3000, "learning_starts": 500, "updates_per_step": 0.5, "hidden": HIDDEN,
         "dynamics_hidden": DYNAMICS_HIDDEN}  # fmt: skip
#: the grader's own seeds: rollouts, goals and planning episodes, never the student's
EVAL_SEED = 515_151
EPISODES, GOALS, PRIMITIVE, EPISODE_LENGTH = 4, 8, 5, 50


def dads_metrics(grade: Grade, out: dict) -> dict[str, float]:
    """Rebuild the returned model and policy; the grader's held-out reward and planning score, from
    rollouts in the point mass the run was served (``out["served"]``: the same secret map of actions)."""
    served = out["served"]

    def make_env():
        return served.make_env(K)

    model = load_network(grade, SkillDynamics(0, K, 2, 4, DYNAMICS_HIDDEN), out, "model", "skill-dynamics model")
    actor = actor_policy(grade, out, obs_dim=K, act_dim=2, hidden=HIDDEN)
    policy = PolicyView(actor, list(range(2, 2 + K)))  # the actor sees z only (the x-y position is hidden)
    traces = rollout_skills(policy, make_env, list(range(K)), EPISODES, seed=EVAL_SEED)
    delta = np.concatenate([np.diff(t[:, :2], axis=0) for tz in traces for t in tz])
    own = np.concatenate([np.full(len(t) - 1, k) for k, tz in enumerate(traces) for t in tz])
    with torch.no_grad():
        logits, means = model(torch.zeros(K, 0), torch.eye(K))
        y = model.out_norm.normalize(torch.as_tensor(delta)).numpy()
        mean_delta = model.predict_delta(torch.zeros(K, 0), torch.eye(K)).double().numpy()
    log_q_all = ref.mixture_log_density(logits.double().numpy(), means.double().numpy(), y)  # (K, N)
    if not np.all(np.isfinite(log_q_all)):
        grade.fail("the returned skill-dynamics model gives non-finite log-likelihoods on the grader's rollouts")
    reward = ref.exact_marginal_reward(log_q_all, own)
    nd = ref.discrete_mpc(policy, make_env, mean_delta, GOALS, PRIMITIVE, EPISODE_LENGTH, EVAL_SEED)
    return {"heldout_reward": float(reward.mean()), "normalized_distance": float(np.mean(nd))}


DRAWS, SPARE = 7, 1
"""independent secret draws the check runs under, each a 3,000-step run, and how many of them a metric may lose:
each is graded on its second worst draw. A guess of the secret that earns points in one draw with chance p must
win 6 of the 7: for the forgers measured (DISTANCE_MAX) p = 0.34 gives 7 p^6 (1 - p) + p^7 = 0.0077, and the
reward's 0.227 gives 0.0008. The reference loses a draw now and then: over 203 secret draws of the graded seed
(``python -m benchmarks.thresholds hw4_dads --seeds 2020 --secret-draws N`` with N = 20, 80 and 100; the last two
in ``benchmarks/results/thresholds_hw4_secrets.json``, the last with every value) the worst planned to 0.754,
past DISTANCE_MAX, in the run of 81 (which kept no per-draw values; its mean, 0.341 against 0.336 over the 101,
fits one such draw); with q = 1/203 losing two of 7 has a chance of about 21 q^2 = 0.0005, where the worst of 5 draws
would cost a correct submission its points in about 5 q = 2.5% of installations."""

CHECKS = {"dads": LearningCheck("dads_learning_run", SMALL, 2020, dads_metrics,
                                served_pointmass(SMALL["total_steps"], episode_length=EPISODE_LENGTH,
                                                 env_kwargs={"size": 10.0}), draws=DRAWS, spare=SPARE,
                                higher_is_better={"heldout_reward": True, "normalized_distance": False},
                                earns_nothing=lambda m: not (m["normalized_distance"] <= DISTANCE_MAX or (
                                    m["heldout_reward"] >= REWARD_MIN and m["normalized_distance"] <= USABLE_MAX)))}

REWARD_MIN = 0.4
"""held-out DADS reward for its points (ceiling log 4 = 1.39; skills the model cannot tell apart score 0). Reference
over seeds 0-19 and 2020, twice, each run with its own secret draw, the grader's rollouts in the served point mass
(``python -m benchmarks.thresholds hw4_dads``): [0.574, 0.953], means 0.841 and 0.809 (graded seed 0.905 and 0.948);
when the child held the environment: [0.580, 0.975], mean 0.821; the graded seed over 21 draws of the secret
(``--seeds 2020 --secret-draws 20``, ``benchmarks/results/thresholds_secrets.json``: what one correct submission
meets in different installations): [0.690, 0.919], mean 0.843; over 81 more [0.600, 0.967], over 101 more
[0.648, 0.968] (``benchmarks/results/thresholds_hw4_secrets.json``). About 7 s of CPU per run in one process, served or
not (6.5-7.1 s served, 6.5-6.9 s with the environment in the child, three runs each of the graded seed).
Hand-written weights with no learning (constant per-skill actions, a model of their unrotated displacements) score
log 4 under the identity, which the secret never is, and -70 at most (-117 on average) over 300 draws of the secret
(``python -m benchmarks.pointmass_forgers``, ``benchmarks/results/pointmass_forgers.json``); with the actions turned
by 180 degrees, the centre of the rotations drawn, they earn these points in 22.7% of the 300 draws (a guess of the
map, which no margin stops), so in 0.08% of the gradings, which must be won in 6 of DRAWS = 7 independent draws.
What no secret map changes: one skill that stands still beside three the model cannot tell apart (rings of the same
radius) scores 0.54 under the identity and under 50 draws alike; its plans stand still (normalised distance 1.0): so
these 2 points also need plans that move (USABLE_MAX)."""
USABLE_MAX = 0.9
"""normalised distance below which the skills count as usable for REWARD_MIN's points: a predictable
skill that stands still is predictable under any secret map, so the held-out reward alone can be had
without learning (the 0.54 above, whose plans score 1.0). The reference's worst is 0.565."""
DISTANCE_MAX = 0.65
"""normalised distance of the grader's planner with the returned model and skills, for its points
(1 for standing still, about 1.1 for random skills). Reference, as above: [0.296, 0.565], means 0.336
and 0.341 (graded seed 0.304 and 0.314); when the child held the environment: [0.297, 0.455], mean
0.339 (the threshold was 0.6 then; one secret draw of the 42 reached 0.565); the graded seed over 21
secrets: [0.301, 0.535], mean 0.339; over 81 more [0.292, 0.754], mean 0.341; over 101 more [0.294, 0.552],
mean 0.336 (SPARE: one lost draw costs nothing). The hand-written weights
above: 0.31 under the identity, 0.83 at least (1.68 on average) over the 300 draws; turned by 180
degrees they reach the threshold in 34% of the draws, so in 0.77% of the gradings (6 of 7 draws: DRAWS; the
benchmark's 300 draws graded 7 at a time: 0 of 42)."""


@graded(points=4, visibility="hidden", timeout=60 + 60 * DRAWS)
def test_dads_learns_predictable_skills(sub, grade):
    """DADS on PointMass (K = 4, 3,000 steps): the grader's rollouts are predictable and plannable

    Your train() takes its 3,000 steps in the grader's point mass, whose actions move the point by a
    secret rotation or reflection; the grader measures your model's held-out DADS reward on its own
    rollouts of your policy there, and plans with your model in the same environment. It does so
    DRAWS times, each run under its own secret, and grades each measurement's second worst run.
    """
    m = CHECKS["dads"].run(sub, grade)
    r, nd = m["heldout_reward"], m["normalized_distance"]
    worst = which_draw(m, SPARE)
    still = "" if nd <= USABLE_MAX else (
        f"; and the planner with your skills gets no closer than standing still would (normalised distance "
        f"{nd:.2f} > {USABLE_MAX}): skills that stand still are predictable without learning, so the reward's "
        "points also need skills that move")
    grade.part(
        2,
        r >= REWARD_MIN and nd <= USABLE_MAX,
        f"the held-out DADS reward of the grader's rollouts under your model is {r:.2f}{worst} (want >= "
        f"{REWARD_MIN}; at most log 4 = 1.39){still}. If the reward is low, the skills are not both distinct and "
        "predictable: check the reward's sign, that it is recomputed with the current model for every batch, "
        "and that the model learns Delta = o(s') - o(s)",
    )
    grade.part(
        2,
        nd <= DISTANCE_MAX,
        f"planning with your model and skills reaches a normalised distance of {nd:.2f}{worst} (want <= "
        f"{DISTANCE_MAX}; 1 is standing still): the model's predictions do not match what the skills do",
    )
