"""Hidden learning checks, evaluated here from the returned weights: the learned values against exact
values, the distilled features' blindness to the shadows, and DIVRS skills against DIAYN's.

The child only trains (with the student's functions inside the given loops) and hands back
``state_dict`` weights. Its shadow grid lives here (``environment.py``): phase 1 and distillation
step the grader's batch, whose goals, input columns and state ids are secret; the child commits its
phase-1 networks to the grader before it gets the grid's model (under a fresh secret numbering) for
the exact skill learner. Everything below is computed in the grader, on the real features and with
the grader's own goals and constants (never what the child reports): the grid's states and
transitions, the exact coverage values, forward passes of the committed and returned networks mapped
back to the real input columns, the soft-optimal skills for the returned discriminators, their
occupancies and mutual informations.
"""

import numpy as np
from scipy.special import logsumexp

from assignments.hw7_divrs.features import FeatureConfig
from assignments.hw7_divrs.skills import SkillConfig
from autograder.api import Fail, Grade, StudentError, graded
from autograder.grader.learning import LearningCheck

from . import references as ref
from .environment import served_shadow_grid

GAMMA = FeatureConfig().gamma
"""the source tasks' discount (the given config's; what the child reports is not read)"""
ALPHA, HORIZON = SkillConfig().alpha, SkillConfig().episode_length
"""the skills' temperature and episode length, as the probe's SkillConfig has them"""


def _forward(grade, weights, prefix, x, name):
    try:
        return ref.mlp_forward(weights, prefix, x)
    except (KeyError, ValueError) as err:
        raise Fail(f"{name}: the returned weights do not fit the given architecture ({err})") from None


def value_r2(out: dict, grade, through_distilled: bool = False) -> list[float]:
    """R^2 of the committed value network against the exact coverage values of the grader's goals, per
    task, off the goal cell; ``through_distilled``: with ``psi`` read through the distilled features,
    ``decoder(encoder(s))`` in place of ``psi(s)`` (how much of the values psi_bar carries)."""
    w = out["value_net"]
    x = ref.features()
    states = ref.model()[0]
    if through_distilled:
        code = _forward(grade, out["distilled"], "encoder", x, "encoder")
        try:
            psi = code @ np.asarray(out["distilled"]["decoder.weight"]).T + np.asarray(out["distilled"]["decoder.bias"])
        except (KeyError, ValueError) as err:
            raise Fail(f"the decoder's weights do not fit the given Distilled ({err})") from None
    else:
        psi = _forward(grade, w, "psi", x, "psi")
    goals = [tuple(out["goals"][i : i + 2]) for i in range(0, len(out["goals"]), 2)]
    r2 = []
    for i, g in enumerate(goals):
        onehot = np.zeros(len(goals))
        onehot[i] = 1.0
        try:
            emb = np.asarray(w["task.weight"]) @ onehot + np.asarray(w["task.bias"])
        except (KeyError, ValueError) as err:
            raise Fail(f"the task embedding's weights do not fit the given FactoredValue ({err})") from None
        v = _forward(grade, w, "head", psi * emb, "head")[:, 0]
        exact = ref.coverage_values(g, GAMMA)
        live = ~((states[:, 0] == g[0]) & (states[:, 1] == g[1]))
        grade.check(np.all(np.isfinite(v)), "the learned values contain NaN or inf")
        err = ((v[live] - exact[live]) ** 2).sum()
        r2.append(float(1.0 - err / ((exact[live] - exact[live].mean()) ** 2).sum()))
    return r2


def skills_mi_position(out: dict, method: str, grade) -> float:
    """I(Z; position) of the soft-optimal skills for the returned discriminator (uniform prior, exact)."""
    x = ref.features()
    feats = _forward(grade, out["distilled"], "encoder", x, "encoder") if method == "divrs" else x
    feats = ref.normalise(feats)
    disc = out[method]
    if "means" in disc:
        raise Fail("the learning check uses the reverse objective; got forward-MI means")
    logits = _forward(grade, disc, "net", feats, f"the {method} discriminator (raw observations reaching it?)")
    k = logits.shape[1]
    reward = (logits - logsumexp(logits, axis=1, keepdims=True)).T - np.log(1.0 / k)
    _, nxt, start = ref.model()
    policy = ref.soft_policies(nxt, reward, HORIZON, ALPHA)
    return ref.mi_with_position(ref.visitation(nxt, policy, start))


def shadow_share(out: dict, grade) -> float:
    """The shadows' share of the variance of the returned psi_bar over all states of the grid."""
    return ref.shadow_share(_forward(grade, out["distilled"], "encoder", ref.features(), "encoder"))


def pipeline_metrics(grade: Grade, out: dict) -> dict[str, float]:
    """Every number the pipeline check grades, from the returned weights alone (what
    ``python -m benchmarks.thresholds hw7_divrs`` measures over seeds)."""
    r2, r2_distilled = value_r2(out, grade), value_r2(out, grade, through_distilled=True)
    divrs, diayn = skills_mi_position(out, "divrs", grade), skills_mi_position(out, "diayn", grade)
    return {"value_r2_min": min(r2), "distilled_r2_min": min(r2_distilled), "shadow_share": shadow_share(out, grade),
            "mi_position_divrs": divrs, "mi_position_diayn": diayn, "mi_position_margin": divrs - diayn}  # fmt: skip


CHECKS = {"pipeline": LearningCheck("learn_pipeline", {}, 2024, pipeline_metrics, served_shadow_grid)}
"""the pipeline at the grading budget (the probe's defaults: K = 4 skills, 15 rounds of the exact learner),
its shadow grid served by the grader"""


def _probe(sub, grade, check: LearningCheck):
    env = check.environment(check.seed)
    try:
        out = sub.probe(check.probe, seed=check.seed, serve=env, **check.kwargs)
    except StudentError as err:
        refusal = env.refusal()  # a refused request raises in the child: say what the grader refused
        grade.fail(f"training raised: {err}" + (f" ({refusal})" if refusal else ""))
    return LearningCheck.served(grade, env, out)


R2_MIN = 0.8
CARRIED_R2_MIN = 0.5
"""the values read through psi_bar (``decoder(encoder(s))`` in place of psi): the shadows and skills parts
count only when psi_bar carries them, since an encoder that reads only the position columns (the
one-hot groups of five, visible in the input table) is blind to the shadows without any learning.
Reference in the served grid over seeds 0-19 and 2024: [0.804, 0.982]; the hostile forger of
``tests/malicious/divrs_forger`` (values fitted to the public grid, a hand-built encoder): -0.78"""
SHARE_MAX = 0.05
MARGIN = 0.15
DIVRS_MIN = 0.9


@graded(points=8, visibility="hidden", timeout=120)
def test_divrs_pipeline(sub, grade):
    """DIVRS end to end (seed 2024): values learned, psi_bar blind to the shadows, skills that reach more places

    The shadow grid is the grader's (``environment.py``): secret goals (a pair of adjacent corners),
    secret input columns and state ids, the networks committed before the model is handed out.
    Measured on the reference at this budget (256,000 transitions, 400 distillation steps, K = 4
    skills, 15 rounds of the exact learner) in the served grid, ``python -m benchmarks.thresholds
    hw7_divrs`` over seeds 0-19 and 2024, each run under its own secret draw: the worse task's R^2
    in [0.916, 0.982] (mean 0.959); read through psi_bar, [0.804, 0.982] (mean 0.933); the shadows'
    share of psi_bar's variance in [0.0027, 0.0124] (raw observations: 0.53); I(Z; position) DIVRS
    in [1.036, 1.265] nats, DIAYN in [0.337, 0.842], the difference in [0.351, 0.920] (mean 0.616).
    Before the grid was served (public goals and columns), re-measured the same way: R^2 in
    [0.906, 0.977] (mean 0.958), share in [0.0023, 0.0155], DIVRS in [1.11, 1.26], DIAYN in
    [0.41, 0.81], the difference in [0.36, 0.82] (mean 0.60). Seed 2024 under 21 secret draws
    (``--seeds 2024 --secret-draws 20``, ``benchmarks/results/thresholds_secrets.json``): R^2 in
    [0.936, 0.985], through psi_bar [0.899, 0.983], share [0.0028, 0.0075], DIVRS [1.11, 1.27], DIAYN
    [0.40, 0.87], the difference [0.34, 0.83] (mean 0.62). Thresholds: R^2 >= 0.8, through
    psi_bar >= 0.5, share <= 0.05, difference >= 0.15 with DIVRS >= 0.9. Seed 2024 in one process,
    both ends: 6.3-6.6 s of CPU in the child (5.9-6.5 s before serving), 0.17 s serving the grid and
    0.6 s of measurement in the grader (two other jobs on the machine's two cores).
    """
    out = _probe(sub, grade, CHECKS["pipeline"])
    try:
        carried = value_r2(out, grade, through_distilled=True)
        relevant, read = min(carried) >= CARRIED_R2_MIN, str(np.round(carried, 3).tolist())
    except Fail as err:  # the networks do not fit: the sections that read them say so too
        relevant, read = False, f"not computed: {err}"
    irrelevant = (f"; psi_bar does not carry the values (R^2 of the values read through decoder(encoder(s)): "
                  f"{read}, want >= {CARRIED_R2_MIN}), and features without them say nothing of DIVRS")

    def values():
        r2 = value_r2(out, grade)
        grade.part(2, min(r2) >= R2_MIN,
                   f"R^2 of the learned values against the exact values is {np.round(r2, 3).tolist()} (want >= "
                   f"{R2_MIN}): check td_target (terminations end the bootstrap, truncations do not), "
                   "factored_value and the semi-gradient loss")

    def shadows():
        share = shadow_share(out, grade)
        grade.part(2, share <= SHARE_MAX and relevant,
                   f"the shadows explain {share:.4f} of psi_bar's variance (want <= {SHARE_MAX}; raw observations: "
                   "0.53): check distillation_loss (psi detached, the L1 term) and that the values learned"
                   + ("" if relevant else irrelevant))

    def skills():
        divrs = skills_mi_position(out, "divrs", grade)
        diayn = skills_mi_position(out, "diayn", grade)
        grade.part(4, divrs - diayn >= MARGIN and divrs >= DIVRS_MIN and relevant,
                   f"I(Z; position) of the skills: DIVRS {divrs:.3f}, DIAYN {diayn:.3f} nats (want DIVRS >= "
                   f"{DIVRS_MIN} "
                   f"and ahead by >= {MARGIN}): check reverse_mi_reward and that the discriminator reads psi_bar"
                   + ("" if relevant else irrelevant))

    grade.sections([(2, values), (2, shadows), (4, skills)])
