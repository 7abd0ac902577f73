"""Parts 4-5: choosing a skill zero-shot, the meta-controller's SMDP target, SMERL's reward."""

import numpy as np

from autograder.api import graded


@graded(points=1, visibility="visible")
def test_best_skill(sub, grade):
    """best_skill: the skill with the highest mean return over its rollouts"""
    returns = np.array([[0.0, 10.0, -9.0], [2.0, 2.0, 2.0], [-1.0, 3.0, 0.0], [1.0, 1.5, 1.0]])
    got = sub.call("skills.best_skill", returns)
    hint = " (that is the skill with the best single rollout; average over rollouts)" if got == 0 else ""
    grade.part(1, got == 1, f"best_skill returned {got}, expected 1{hint}")


@graded(points=2, visibility="visible")
def test_smdp_target(sub, grade):
    """smdp_target: discounted rewards while the skill ran, then gamma^steps bootstrap unless terminated"""
    rng = np.random.default_rng(6)
    b, k, gamma = 5, 4, 0.9
    steps = np.array([4, 2, 4, 1, 3])
    rewards = rng.normal(size=(b, k))
    for i in range(b):
        rewards[i, steps[i] :] = 0.0
    term = np.array([0.0, 1.0, 0.0, 0.0, 1.0])
    q = rng.normal(size=b) * 5
    got = grade.array(
        sub.probe("call_torch", "skills.smdp_target", rewards, steps, term, q, gamma, int_args=(1,)),
        shape=(b,),
        name="smdp_target",
    )
    expected = np.array(
        [
            sum(gamma**j * rewards[i, j] for j in range(steps[i])) + (1 - term[i]) * gamma ** steps[i] * q[i]
            for i in range(b)
        ]
    )
    hint = ""
    if np.allclose(got, rewards.sum(1) + (1 - term) * gamma**steps * q):
        hint = " (the rewards inside the skill must be discounted by gamma^i too)"
    elif np.allclose(got, (rewards * gamma ** np.arange(k)).sum(1) + (1 - term) * gamma * q):
        hint = " (bootstrap with gamma^steps: the skill ran several environment steps)"
    elif np.allclose(got, (rewards * gamma ** np.arange(k)).sum(1) + gamma**steps * q):
        hint = " (terminated executions must not bootstrap)"
    grade.part(2, np.allclose(got, expected, atol=1e-8), f"smdp_target is off{hint}")


@graded(points=2, visibility="visible")
def test_smerl_reward(sub, grade):
    """smerl_reward: r + alpha * 1[R >= R* - epsilon] * r_DIAYN, gated on the episode's return"""
    r = np.array([-1.0, -0.5, -0.2, -2.0, 0.0])
    div = np.array([1.0, 2.0, -0.5, 1.5, 0.7])
    ep_ret = np.array([-10.0, -12.0, -11.0, -30.0, -12.5])
    r_star, eps, alpha = -10.0, 2.0, 0.5
    got = grade.array(
        sub.probe("call_torch", "smerl.smerl_reward", r, div, ep_ret, r_star, eps, alpha),
        shape=(5,),
        name="smerl_reward",
    )
    expected = np.array([r[i] + alpha * div[i] * float(ep_ret[i] >= r_star - eps) for i in range(5)])
    hint = ""
    if np.allclose(got, r + alpha * div * (ep_ret > r_star - eps)):
        hint = " (a return of exactly R* - epsilon counts as near-optimal: use >=)"
    elif np.allclose(got, r + alpha * div * (ep_ret >= r_star + eps)):
        hint = " (the slack is R* - epsilon, below the optimum)"
    elif np.allclose(got, r + alpha * div):
        hint = " (the diversity reward must be gated by 1[R >= R* - epsilon])"
    grade.part(2, np.allclose(got, expected), f"smerl_reward is off{hint}")
