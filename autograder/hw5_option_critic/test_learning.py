"""Part 3: small seeded learning checks, many runs at once (the reference's spread over seeds is in each docstring).

A run starts from a uniformly random cell; a random walk needs about 350 steps to the east
hallway (1000 at most), the optimal policy about 15.
"""

from autograder.api import graded

SMALL = {"runs": 50, "episodes": 150, "switch_episode": None}


def _curve(out, grade, episodes):
    return grade.array(out["curve"], shape=(episodes,), name="mean steps per episode")


@graded(points=3, visibility="visible", timeout=60)
def test_option_critic_learns(sub, grade):
    """option-critic: 50 runs x 150 episodes reach the east hallway in few steps, and terminations move

    Reference, 12 groups of 50 independent runs (seed 1, 600 runs at once): mean steps over
    episodes 100-150 in [71.1, 79.4], std of the run-averaged beta in [0.0100, 0.0121] (mean 0.505);
    thresholds 100 and 0.004.
    """
    out = sub.probe("learn", "option_critic", seed=2024, **SMALL)
    curve = _curve(out, grade, 150)
    last = curve[-50:].mean()
    grade.part(2, last < 100, f"option-critic needs {last:.0f} steps per episode after 100 episodes (the reference "
               "about 75, a random walk about 350): check critic_target, intra_option_gradient and their signs")
    beta = grade.array(out["termination"], shape=(104, 4), name="mean termination probabilities")
    grade.part(1, beta.std() > 0.004 and abs(beta.mean() - 0.5) < 0.2,
               "the terminations barely moved from 0.5 (or all collapsed): check termination_gradient")


@graded(points=2, visibility="visible", timeout=60)
def test_actor_critic_learns(sub, grade):
    """AC-PG: 50 runs x 150 episodes learn to reach the goal

    Reference, 12 groups of 50 independent runs (seed 1): mean steps over episodes 100-150 in
    [45.2, 47.3]; threshold 70.
    """
    curve = _curve(sub.probe("learn", "actor_critic", seed=2024, **SMALL), grade, 150)
    last = curve[-50:].mean()
    grade.check(last < 70, f"AC-PG needs {last:.0f} steps per episode after 100 episodes (reference about 46): "
                "it reuses critic_target (beta = 0) and intra_option_gradient")


@graded(points=2, visibility="visible", timeout=60)
def test_sarsa_learns(sub, grade):
    """SARSA(0): 50 runs x 150 episodes learn to reach the goal

    Reference, 12 groups of 50 independent runs (seed 1): mean steps over episodes 100-150 in
    [46.8, 55.4]; threshold 80.
    """
    curve = _curve(sub.probe("learn", "sarsa", seed=2024, **SMALL), grade, 150)
    last = curve[-50:].mean()
    grade.check(last < 80, f"SARSA(0) needs {last:.0f} steps per episode after 100 episodes (reference about 50): "
                "check sarsa_target and boltzmann")


@graded(points=3, visibility="hidden", timeout=60)
def test_option_critic_recovers(sub, grade):
    """option-critic: after the goal moves (episode 150), 50 runs recover within 50 episodes

    Reference, 12 groups of 50 independent runs (seed 1): mean steps over episodes 150-200 in
    [120.5, 153.6]; threshold 200 (a random walk needs about 350).
    """
    out = sub.probe("learn", "option_critic", seed=77, runs=50, episodes=200, switch_episode=150)
    curve = _curve(out, grade, 200)
    after = curve[150:].mean()
    grade.check(after < 200, f"after the goal moves option-critic needs {after:.0f} steps per episode over the "
                "next 50 episodes (the reference about 140)")
