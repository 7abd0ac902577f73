"""Buggy variants of hw7_divrs and the graded tests that catch them."""

from tests.zoo import Mutant

MUTANTS = [
    Mutant(
        "concatenation_instead_of_product",
        "features.py",
        old="return head(psi * task_embedding).squeeze(-1)",
        new="return head(torch.cat([psi, task_embedding], -1)[:, : psi.shape[1]]).squeeze(-1)",
        catches=["test_factored_value"],
        why="features and task meet by concatenation (cut to fit the head): psi is no longer shared by the tasks",
    ),
    Mutant(
        "bootstrap_on_termination",
        "features.py",
        old="return reward + gamma * (1.0 - terminated.to(reward.dtype)) * next_value",
        new="return reward + gamma * next_value",
        catches=["test_td_target", "test_policy_evaluation_loss", "test_features_math_other_inputs"],
        why="the target bootstraps from a terminal state, whose future is worth nothing",
    ),
    Mutant(
        "stop_bootstrap_on_truncation",
        "features.py",
        old="return reward + gamma * (1.0 - terminated.to(reward.dtype)) * next_value",
        new="return reward + gamma * (1.0 - torch.maximum(terminated.to(reward.dtype), truncated.to(reward.dtype)))"
        " * next_value",
        catches=["test_td_target", "test_policy_evaluation_loss", "test_features_math_other_inputs"],
        why="a time limit is treated as a terminal state",
    ),
    Mutant(
        "full_gradient_td",
        "features.py",
        old="""    with torch.no_grad():
        target = td_target(reward, net(next_obs, task), terminated, truncated, gamma)""",
        new="""    target = td_target(reward, net(next_obs, task), terminated, truncated, gamma)""",
        catches=["test_policy_evaluation_loss", "test_features_math_other_inputs"],
        why="the gradient flows through V(s', i): residual gradient, not Alg. 2's semi-gradient TD",
    ),
    Mutant(
        "psi_not_detached",
        "features.py",
        old="""    with torch.no_grad():
        psi = psi_net(obs)""",
        new="""    psi = psi_net(obs)""",
        catches=["test_distillation_loss"],
        why="the teacher psi gets gradients from the distillation loss and drifts towards the student",
    ),
    Mutant(
        "distillation_without_l1",
        "features.py",
        old="return (((recon - psi) ** 2).sum(-1) + l1 * code.abs().sum(-1)).mean()",
        new="return ((recon - psi) ** 2).sum(-1).mean()",
        catches=["test_distillation_loss", "test_features_math_other_inputs"],
        why="the L1 penalty on the bottleneck is missing",
    ),
    Mutant(
        "raw_observation_to_discriminator",
        "skills.py",
        old="""    if encoder is None:
        return obs_features.detach()""",
        new="""    if encoder is None or True:
        return obs_features.detach()""",
        catches=["test_discriminator_features", "test_skills_keep_features_frozen", "test_divrs_pipeline"],
        why="DIVRS's discriminator reads the raw observation, shadows and all: DIVRS becomes DIAYN",
    ),
    Mutant(
        "encoder_not_frozen",
        "skills.py",
        old="""    with torch.no_grad():
        return encoder(obs_features)""",
        new="""    return encoder(obs_features)""",
        catches=["test_discriminator_features"],
        why="psi_bar is computed with a graph: the discriminator's loss can reach the encoder",
    ),
    Mutant(
        "sigma_for_sigma_squared",
        "skills.py",
        old="log_q = -0.5 * sq / sigma**2 - 0.5 * d * float(np.log(2 * np.pi * sigma**2))",
        new="log_q = -0.5 * sq / sigma - 0.5 * d * float(np.log(2 * np.pi * sigma))",
        catches=["test_forward_mi_reward", "test_forward_equals_reverse_with_gaussian_logits"],
        why="the Gaussian uses sigma where its variance sigma^2 belongs",
    ),
    Mutant(
        "forward_mi_without_normaliser",
        "skills.py",
        old="return own - torch.logsumexp(log_q + log_p_z[None, :], dim=-1)",
        new="return own",
        catches=["test_forward_mi_reward", "test_forward_equals_reverse_with_gaussian_logits"],
        why="Eq. 4 without log sum_z' q(x|z') p(z'): skills are pulled to their means but never apart",
    ),
    Mutant(
        "reverse_mi_without_log_prior",
        "skills.py",
        old="    return log_q - log_p_z[skill.long()]",
        new="    return log_q",
        catches=["test_reverse_mi_reward", "test_forward_equals_reverse_with_gaussian_logits"],
        why="drops -log p(z): the reward is always negative",
    ),
    Mutant(
        "mean_update_ignores_weights",
        "skills.py",
        old="    w = weights.to(features.dtype)\n",
        new="    w = torch.ones_like(weights, dtype=features.dtype)\n",
        catches=["test_forward_mi_mean_update"],
        why="the means ignore the occupancy weights",
    ),
    Mutant(
        "hard_max_in_soft_target",
        "skills.py",
        old="    v = m + alpha * np.log(np.exp((q_next - m[:, None]) / alpha).sum(axis=1))",
        new="    v = m",
        catches=["test_soft_q_target"],
        why="the soft value is replaced by the hard max",
    ),
    Mutant(
        "mutual_information_in_bits",
        "information.py",
        old="logs = np.log(joint) - np.log(px)",
        new="logs = np.log2(joint) - np.log(px)",
        count=1,
        catches=["test_mutual_information", "test_information_other_tables"],
        why="one of the logs in base 2 (mixes bits and nats)",
    ),
    Mutant(
        "joint_without_prior",
        "information.py",
        old="    return out * prior[:, None]",
        new="    return out",
        catches=["test_skill_feature_joint", "test_information_other_tables"],
        why="the joint's rows are the visitations, not p(z) times them",
    ),
]
