"""Part 3: small seeded learning checks, many runs at once, evaluated by the grader.

Your train() runs in the sandbox, but its four-rooms runs live in the grader: the FourRoomsBatch
that ``FourRoomsBatch.from_config`` gives it steps the grader's runs, which show the cells under
secret ids (and the actions shuffled per cell), so only what your code learns from them counts.
Tables from a run that did not finish its episodes there earn nothing. train() hands back the
learned tables (option values, intra-option policies, terminations; policies; Q); the grader maps
them back to the real cells and runs them itself on 50 fresh four-rooms runs of 20 episodes each
from random start cells, with its own seed, and counts the steps to the goal. A
random walk needs about 350 steps to the east hallway (1000 at most), the optimal policy about 15.
Each threshold's docstring gives the reference's spread over seeds, measured with
``python -m benchmarks.thresholds hw5_option_critic`` (which runs these same measurements). The
spreads over seeds 0-19 were measured while the runs still lived in the child (one generator for
the agent and its runs, no relabelling); the served runs draw from the grader's generator and
shuffle the actions per cell, so each seed's value differs, while the distribution over seeds is
the same (relabelling states and actions is a symmetry of the given tabular loops).
"""

from autograder.api import Grade, graded
from autograder.grader.artefacts import table_of
from autograder.grader.learning import LearningCheck
from autograder.hw5_option_critic.environment import served_four_rooms
from autograder.hw5_option_critic.references import boltzmann_rows, flat_policy_steps, option_policy_steps
from rlcourse.envs.four_rooms import EAST_HALLWAY, LOWER_RIGHT_ROOM, N_ACTIONS, N_STATES

RUNS, EVAL_EPISODES, EVAL_SEED = 50, 20, 9_091
SMALL = {"num_runs": RUNS, "episodes": 150, "switch_episode": None}
"""the config train() is given; its runs are the grader's (``environment``), the goal's move included"""
#: the cell the goal moves to in the recovery check (the middle of the lower-right room)
NEW_GOAL = int(LOWER_RIGHT_ROOM[len(LOWER_RIGHT_ROOM) // 2])
S, O, A = N_STATES, 4, N_ACTIONS


def _options(grade: Grade, out: dict):
    q_omega = table_of(grade, out, "q_omega", (RUNS, S, O), "Q_Omega (option values)")
    policy = table_of(grade, out, "policy", (RUNS, S, O, A), "intra-option policies")
    beta = table_of(grade, out, "termination", (RUNS, S, O), "terminations")
    return q_omega, policy, beta


def option_critic_metrics(grade: Grade, out: dict, goal: int = EAST_HALLWAY) -> dict[str, float]:
    q_omega, policy, beta = _options(grade, out)
    mean_beta = beta.mean(axis=0)
    return {
        "steps": float(option_policy_steps(q_omega, policy, beta, 0.01, goal, EVAL_EPISODES, EVAL_SEED).mean()),
        "beta_std": float(mean_beta.std()),
        "beta_mean": float(mean_beta.mean()),
    }


def actor_critic_metrics(grade: Grade, out: dict) -> dict[str, float]:
    policy = table_of(grade, out, "policy", (RUNS, S, A), "policy")
    return {"steps": float(flat_policy_steps(policy, EAST_HALLWAY, EVAL_EPISODES, EVAL_SEED).mean())}


def sarsa_metrics(grade: Grade, out: dict) -> dict[str, float]:
    q = table_of(grade, out, "q", (RUNS, S, A), "Q")
    steps = flat_policy_steps(boltzmann_rows(q, 0.01), EAST_HALLWAY, EVAL_EPISODES, EVAL_SEED).mean()
    return {"steps": float(steps)}


def recovery_metrics(grade: Grade, out: dict) -> dict[str, float]:
    return option_critic_metrics(grade, out, goal=NEW_GOAL)


CHECKS = {
    "option_critic": LearningCheck("learn", {"agent": "option_critic", **SMALL}, 2024, option_critic_metrics,
                                   served_four_rooms(RUNS, 150)),
    "actor_critic": LearningCheck("learn", {"agent": "actor_critic", **SMALL}, 2024, actor_critic_metrics,
                                  served_four_rooms(RUNS, 150)),
    "sarsa": LearningCheck("learn", {"agent": "sarsa", **SMALL}, 2024, sarsa_metrics, served_four_rooms(RUNS, 150)),
    "option_critic_recovers": LearningCheck(
        "learn", {"agent": "option_critic", **SMALL, "episodes": 200}, 77, recovery_metrics,
        served_four_rooms(RUNS, 200, switch_episode=150, switch_goals=(NEW_GOAL,))),  # fmt: skip
}

OC_STEPS = 100
"""option-critic steps per evaluation episode, for 2 of 3 points. Reference over seeds 0-19 and 2024:
[51.96, 61.87], mean 56.1 (graded seed 55.6); served runs, graded seed: 57.1. The served grid's secret
labels of the states relabel a table and change nothing the grader measures: 21 secret draws of the graded
seed give 57.13 each (as do AC-PG's 35.89 and SARSA's 49.53; ``--secret-draws 20``,
``benchmarks/results/thresholds_secrets.json``)."""
BETA_STD = 0.004
"""std over states and options of the run-averaged terminations, which must move away from 0.5.
Reference: [0.0105, 0.0120] (mean of beta in [0.5045, 0.5051]); served runs, graded seed: 0.0112
(mean 0.5048)."""
AC_STEPS = 70
"""AC-PG steps per evaluation episode. Reference: [33.1, 38.5], mean 35.2 (graded seed 35.8);
served runs, graded seed: 35.9."""
SARSA_STEPS = 80
"""SARSA(0) steps per evaluation episode. Reference: [43.8, 57.7], mean 50.0 (graded seed 54.7);
served runs, graded seed: 49.5."""
RECOVER_STEPS = 150
"""option-critic steps per evaluation episode to the moved goal, 50 episodes after the move.
Reference over seeds 0-19 and 77: [55.3, 72.2], mean 61.6 (graded seed 58.8); served runs, graded
seed: 61.3 (61.26 under each of 21 secret draws). Options that never adapted would need hundreds."""


@graded(points=3, visibility="visible", timeout=180)
def test_option_critic_learns(sub, grade):
    """option-critic: after 150 episodes of 50 runs, the learned options reach the east hallway in few steps"""
    m = CHECKS["option_critic"].run(sub, grade)
    grade.part(2, m["steps"] < OC_STEPS, f"the learned options need {m['steps']:.0f} steps per episode to the east "
               f"hallway (want < {OC_STEPS}; a random walk needs about 350): check critic_target, "
               "intra_option_gradient and their signs")
    grade.part(1, m["steps"] < OC_STEPS and m["beta_std"] > BETA_STD and abs(m["beta_mean"] - 0.5) < 0.2,
               "the terminations of working options should have moved away from 0.5 (without collapsing): "
               "check termination_gradient")


@graded(points=2, visibility="visible", timeout=180)
def test_actor_critic_learns(sub, grade):
    """AC-PG: after 150 episodes of 50 runs, the learned policy reaches the goal"""
    steps = CHECKS["actor_critic"].run(sub, grade)["steps"]
    grade.check(steps < AC_STEPS, f"the learned AC-PG policy needs {steps:.0f} steps per episode (want < {AC_STEPS}): "
                "it reuses critic_target (beta = 0) and intra_option_gradient")


@graded(points=2, visibility="visible", timeout=180)
def test_sarsa_learns(sub, grade):
    """SARSA(0): after 150 episodes of 50 runs, the Boltzmann policy of the learned Q reaches the goal"""
    steps = CHECKS["sarsa"].run(sub, grade)["steps"]
    grade.check(steps < SARSA_STEPS, f"the Boltzmann policy of the learned Q needs {steps:.0f} steps per episode "
                f"(want < {SARSA_STEPS}): check sarsa_target and boltzmann")


@graded(points=3, visibility="hidden", timeout=180)
def test_option_critic_recovers(sub, grade):
    """option-critic: 50 episodes after the goal moves (episode 150), the options reach the new goal"""
    steps = CHECKS["option_critic_recovers"].run(sub, grade)["steps"]
    grade.check(steps < RECOVER_STEPS, f"50 episodes after the goal moved, the options need {steps:.0f} steps "
                f"per episode to the new goal (want < {RECOVER_STEPS})")
