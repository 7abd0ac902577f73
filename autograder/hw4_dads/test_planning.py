"""Part 5: planning in skill space: MPPI's weights and mean, smoothing, model rollouts, the
planner on known dynamics against a grid search, the MPC loop, the discrete chooser, the metric."""

import numpy as np
from scipy import stats

from autograder.api import StudentError, graded
from autograder.hw4_dads import references as ref
from autograder.hw4_dads.references import probe_as


@graded(points=3, visibility="visible")
def test_mppi_weights_and_mean(sub, grade):
    """mppi_weights / mppi_mean: shift-invariant, finite at large returns, limits gamma -> 0 and infinity"""
    rng = np.random.default_rng(30)
    returns = rng.normal(size=7) * 2
    cands = rng.uniform(-1, 1, size=(7, 3, 2))

    def eq7():
        w = grade.array(sub.call("planning.mppi_weights", returns, 0.7), shape=(7,), name="mppi_weights")
        exp_w = ref.mppi_weights(returns, 0.7)
        hint = ""
        if np.allclose(w, ref.mppi_weights(-returns, 0.7)):
            hint = " (the weights favour low returns: MPPI maximises the return)"
        grade.check(
            np.allclose(w, exp_w, atol=1e-12), f"mppi_weights is not exp(gamma R_k) / sum_p exp(gamma R_p){hint}"
        )
        mu = grade.array(sub.call("planning.mppi_mean", cands, returns, 0.7), shape=(3, 2), name="mppi_mean")
        num = sum(np.exp(0.7 * returns[k]) * cands[k] for k in range(7))
        grade.part(
            1,
            np.allclose(mu, num / np.exp(0.7 * returns).sum(), atol=1e-12),
            "mppi_mean is not sum_k w_k z_k over the K candidates",
        )

    def stable():
        for shift, gam in ((1e4, 10.0), (-1e4, 10.0), (0.0, 300.0)):
            r = returns * 3 + shift
            w = grade.array(
                sub.call("planning.mppi_weights", r, gam), shape=(7,), name=f"mppi_weights(R + {shift:g}, {gam:g})"
            )
            grade.check(
                np.allclose(w, ref.mppi_weights(r, gam), atol=1e-9),
                f"mppi_weights changes (or overflows) when every return is shifted by {shift:g} or gamma = {gam:g}: "
                "subtract max R before exp(), the weights are invariant to it",
            )
        grade.part(1, True, "")

    def limits():
        w0 = grade.array(sub.call("planning.mppi_weights", returns, 0.0), shape=(7,), name="mppi_weights(gamma=0)")
        winf = grade.array(sub.call("planning.mppi_weights", returns, 1e6), shape=(7,), name="mppi_weights(gamma=1e6)")
        grade.part(
            1,
            np.allclose(w0, 1 / 7) and np.allclose(winf, np.eye(7)[np.argmax(returns)], atol=1e-9),
            "mppi_weights: gamma = 0 should give uniform weights and gamma -> infinity all the weight on the best "
            "candidate",
        )

    grade.sections([(1, eq7), (1, stable), (1, limits)])


@graded(points=1, visibility="visible")
def test_smooth_sequences(sub, grade):
    """smooth_sequences: z_t <- beta z_{t-1} + (1 - beta) z_t along each plan, with the smoothed z_{t-1}"""
    rng = np.random.default_rng(31)
    seq = rng.uniform(-1, 1, size=(5, 4, 2))
    got = grade.array(sub.call("planning.smooth_sequences", seq, 0.7), shape=seq.shape, name="smooth_sequences")
    expected = seq.copy()
    for t in range(1, 4):
        expected[:, t] = 0.7 * expected[:, t - 1] + 0.3 * seq[:, t]
    raw = seq.copy()
    raw[:, 1:] = 0.7 * seq[:, :-1] + 0.3 * seq[:, 1:]
    hint = ""
    if np.allclose(got, raw):
        hint = " (it mixes in the unsmoothed previous primitive: use the already smoothed z_{t-1})"
    elif not np.allclose(got[:, 0], seq[:, 0]):
        hint = " (the first primitive must stay as it is)"
    grade.part(1, np.allclose(got, expected, atol=1e-12), f"smooth_sequences is off{hint}")


@graded(points=2, visibility="visible")
def test_rollout_returns(sub, grade):
    """rollout_returns: H_P primitives of H_Z model steps each, summing the reward, all plans batched"""
    rng = np.random.default_rng(32)
    seq = rng.uniform(-1, 1, size=(6, 3, 2))
    start, goal = np.array([0.2, -0.1]), np.array([0.5, 0.4])
    out = probe_as(sub, "planning.rollout_returns", "rollout_case", "wavy", start, seq, 4, goal)
    got = grade.array(out["returns"], shape=(6,), name="rollout_returns")
    expected = ref.rollout_returns("wavy", start, seq, 4, goal)
    hint = ""
    if np.allclose(got, ref.rollout_returns("wavy", start, seq[:, :1], 4, goal)):
        hint = " (only the first primitive was simulated)"
    elif np.allclose(got, ref.rollout_returns("wavy", start, seq, 1, goal)):
        hint = " (each primitive must be held for primitive_horizon model steps)"
    grade.part(1, np.allclose(got, expected, atol=1e-9), f"rollout_returns is off{hint}")
    grade.part(
        1,
        len(out["calls"]) == 12 and all(c == 6 for c in out["calls"]),
        f"rollout_returns should call the model H_P * H_Z = 12 times on all 6 plans at once; it made "
        f"{len(out['calls'])} calls of sizes {sorted(set(out['calls']))}",
    )


@graded(points=3, visibility="visible")
def test_plan_skills_finds_the_grid_optimum(sub, grade):
    """plan_skills: on known dynamics o' = o + 0.1 z, MPPI's plan is nearly as good as a grid search

    Measured on the reference over seeds 0-29 (K = 100, R = 10, gamma = 100, H_Z = 5): return gap to the
    401 x 401 grid optimum at most 0.104 (interior goal (0.3, -0.2)) and 0.007 (goal (0.6, 0.1)); a
    random skill loses 1.5, standing still 1.2-1.5. Threshold 0.25; the far goal (3, 2) (H_Z = 10, returns
    about -30) needs weights that survive exp(gamma R) underflow.
    """
    kwargs = {"num_candidates": 100, "refine_steps": 10, "mppi_gamma": 100.0, "smoothing_beta": 0.9}

    def case(goal, horizon, seed):
        def run():
            kw = {**kwargs, "primitive_horizon": horizon}
            start = np.zeros(2)
            init = np.random.default_rng(seed).normal(size=(1, 2))
            try:
                out = probe_as(sub, "planning.plan_skills", "plan_case", "linear", start, init, goal, seed, kw)
            except StudentError as err:
                hint = ""
                if "finite" in str(err) or "NaN" in str(err):
                    hint = " (NaN in the plan: did exp(gamma R) of the weights overflow or underflow? subtract max R)"
                grade.fail(f"{err}{hint}")
            mean = grade.array(out["mean"], shape=(1, 2), name="plan_skills")
            best_z, best = ref.grid_optimum(goal, horizon)
            got = ref.rollout_returns("linear", start, mean[None], horizon, goal)[0]
            gap = best - got
            hint = ""
            if gap > 1.0:
                hint = " (far worse than a random skill: does MPPI maximise the return, with the max-shifted weights?)"
            grade.part(
                1,
                gap <= 0.25,
                f"plan_skills toward goal {goal} returned z = {np.round(mean[0], 3)} with model return {got:.3f}; "
                f"the grid optimum z = {np.round(best_z, 3)} returns {best:.3f} (gap {gap:.3f} > 0.25){hint}",
            )

        return run

    grade.sections([(1, case([0.3, -0.2], 5, 0)), (1, case([-0.25, 0.35], 5, 1)), (1, case([3.0, 2.0], 10, 2))])


@graded(points=1, visibility="visible")
def test_shift_plan(sub, grade):
    """shift_plan: drop the executed primitive, move the rest forward, append a fresh N(0, I) mean"""
    mean = np.arange(8.0).reshape(4, 2)
    out = probe_as(sub, "planning.shift_plan", "shift_case", mean, 0, 2000)
    once = grade.array(out["once"], shape=(4, 2), name="shift_plan")
    fresh = grade.array(out["fresh"], shape=(2000, 2), name="fresh rows of shift_plan")
    hint = ""
    if np.allclose(once, mean):
        hint = " (the plan was not shifted: the next decision would re-execute the same first primitive)"
    elif np.allclose(once[1:], mean[:-1]):
        hint = " (shifted the wrong way: the first primitive was executed, drop it)"
    ps = [stats.kstest(fresh[:, j], "norm").pvalue for j in range(2)]
    grade.part(
        1,
        np.allclose(once[:-1], mean[1:]) and min(ps) > 1e-4,
        f"shift_plan should return [mean[1:], fresh ~ N(0, I)] (KS p of the fresh rows {np.round(ps, 5).tolist()})"
        f"{hint}",
    )


@graded(points=3, visibility="visible")
def test_mpc_episode(sub, grade):
    """mpc_episode: plan, execute the first primitive, continue from where it ended, shift the plan"""
    rng = np.random.default_rng(33)
    n, hp, d, hz = 4, 3, 2, 5
    init = rng.normal(size=(hp, d))
    refined = rng.uniform(-1, 1, size=(n, hp, d))
    paths = rng.normal(size=(n, hz, 2)).cumsum(1)
    start = np.array([0.1, -0.2])
    out = probe_as(sub, "planning.mpc_episode", "mpc_case", start, init, refined, paths, 5)
    executed = grade.array(out["executed"], shape=(n, d), name="the skills given to execute")
    skills = grade.array(out["skills"], shape=(n, d), name="mpc_episode's skills")
    hint = ""
    if np.allclose(executed, refined[:, -1]):
        hint = " (it executed the last primitive of the plan: execute mean[0])"
    grade.part(
        1,
        np.allclose(executed, refined[:, 0]) and np.allclose(skills, executed),
        f"mpc_episode should execute the first primitive of each refined plan and return them as skills{hint}",
    )
    plan_o = [np.asarray(o) for o in out["plan_o"]]
    plan_mean = [np.asarray(m) for m in out["plan_mean"]]
    ok_o = len(plan_o) == n and np.allclose(plan_o[0], start) and all(
        np.allclose(plan_o[i], paths[i - 1][-1]) for i in range(1, n)
    )
    ok_mean = len(plan_mean) == n and np.allclose(plan_mean[0], init) and all(
        plan_mean[i].shape == (hp, d) and np.allclose(plan_mean[i][:-1], refined[i - 1][1:]) for i in range(1, n)
    )
    hint = ""
    if len(plan_mean) == n and all(np.allclose(plan_mean[i], refined[i - 1]) for i in range(1, n)):
        hint = " (the plan was not shifted after executing its first primitive)"
    grade.part(
        1,
        ok_o and ok_mean,
        "each decision should plan from the last o the previous primitive reached, starting from the shifted "
        f"refined plan (shift_plan){hint}",
    )
    traj = grade.array(out["trajectory"], shape=(n * hz + 1, 2), name="mpc_episode's trajectory")
    grade.part(
        1,
        np.allclose(traj, np.concatenate([start[None], *paths])),
        "the trajectory should be the start followed by every o the executed primitives returned",
    )


def _chooser_expected(table, start, horizon, goal, curl, score="sum"):
    rot = np.array([[np.cos(curl), -np.sin(curl)], [np.sin(curl), np.cos(curl)]])
    scores = []
    for k in range(len(table)):
        o, dists = np.asarray(start, dtype=np.float64), []
        for _ in range(int(horizon)):
            o = rot @ o + table[k]
            dists.append(np.linalg.norm(o - goal))
        scores.append({"sum": -sum(dists), "final": -dists[-1], "first": -dists[0]}[score])
    return int(np.argmax(scores)), scores


@graded(points=2, visibility="visible")
def test_choose_discrete_skill(sub, grade):
    """choose_discrete_skill: simulate every skill for H_Z model steps, keep the best summed reward"""
    # with the curl, skill 0 ends nearest the goal and skill 3 is nearest after one step, but skill 1 is
    # best over the whole primitive (margins 0.10, 0.31 and 1.54 in summed reward)
    table = np.array([[0.04, -0.04], [0.19, 0.03], [-0.16, 0.11], [0.39, 0.28]])
    start, goal, curl, horizon = np.array([0.0, -0.5]), np.array([0.9, 0.6]), 0.35, 6
    k_sum, _ = _chooser_expected(table, start, horizon, goal, curl)
    k_final, _ = _chooser_expected(table, start, horizon, goal, curl, "final")
    k_first, _ = _chooser_expected(table, start, horizon, goal, curl, "first")
    assert len({k_sum, k_final, k_first}) == 3, "the chooser's test case must tell the scores apart"
    out = probe_as(sub, "planning.choose_discrete_skill", "choose_case", table, start, horizon, goal, curl)
    k = out["skill"]
    grade.check(isinstance(k, int), f"choose_discrete_skill should return a Python int, got {type(k).__name__}")
    hints = {
        k_final: " (scored by the final distance only: sum the reward over the simulated steps)",
        k_first: " (scored after the first step only: simulate horizon steps)",
    }
    hint = hints.get(k, "")
    grade.part(1, k == k_sum, f"choose_discrete_skill returned skill {k}, expected {k_sum}{hint}")
    grade.part(
        1,
        len(out["calls"]) == horizon and all(c == len(table) for c in out["calls"]),
        f"choose_discrete_skill should simulate all {len(table)} skills together, {horizon} model calls; it made "
        f"{len(out['calls'])}",
    )


@graded(points=1, visibility="hidden")
def test_choose_discrete_skill_hidden(sub, grade):
    """choose_discrete_skill: another fake model (eight skills, a stronger curl)"""
    rng = np.random.default_rng(34)
    table = rng.normal(size=(8, 2)) * 0.2
    start, goal, curl, horizon = np.array([0.3, 0.1]), np.array([-0.7, 0.8]), 0.6, 9
    k_sum, _ = _chooser_expected(table, start, horizon, goal, curl)
    k = probe_as(sub, "planning.choose_discrete_skill", "choose_case", table, start, horizon, goal, curl)["skill"]
    grade.part(1, k == k_sum, f"choose_discrete_skill returned skill {k}, expected {k_sum}")


@graded(points=2, visibility="visible")
def test_normalized_distance(sub, grade):
    """normalized_distance: (1/H) sum_{t=1..H} ||g - u_t|| / ||g - u_0||, by hand"""
    goal = np.array([3.0, 4.0])
    still = np.zeros((11, 2))
    path = np.array([[0.0, 0.0], [0.6, 0.8], [1.2, 1.6], [1.8, 2.4], [2.4, 3.2], [3.0, 4.0]])
    # distances 5, 4, 3, 2, 1, 0: (4 + 3 + 2 + 1 + 0) / 5 / 5 = 0.4
    got_still = grade.scalar(sub.call("planning.normalized_distance", still, goal), name="normalized_distance")
    got_path = grade.scalar(sub.call("planning.normalized_distance", path, goal), name="normalized_distance")
    hint = ""
    if np.isclose(got_path, 15 / 6 / 5):
        hint = " (u_0 is not one of the H terms: average over t = 1..H)"
    elif np.isclose(got_path, 10 / 6 / 5):
        hint = " (divide by H, the number of steps, not H + 1)"
    grade.part(
        1,
        np.isclose(got_still, 1.0) and np.isclose(got_path, 0.4),
        f"normalized_distance: standing still should give 1 (got {got_still:.4g}) and the straight path 0.4 "
        f"(got {got_path:.4g}){hint}",
    )
    rng = np.random.default_rng(35)
    walk = np.concatenate([[[0.5, -0.5]], rng.normal(size=(20, 2)) * 0.3]).cumsum(0)
    g2 = np.array([-2.0, 1.0])
    got = grade.scalar(sub.call("planning.normalized_distance", walk, g2), name="normalized_distance")
    d = np.linalg.norm(g2 - walk, axis=1)
    expected = sum(d[1:]) / 20 / d[0]
    hint = ""
    if np.isclose(got, sum(d[1:]) / 20 / d[-1]):
        hint = " (normalised by the final distance: the paper divides by the start's distance)"
    grade.part(1, np.isclose(got, expected), f"normalized_distance of a walk: {got:.5f}, expected {expected:.5f}{hint}")
