"""The course's environments, registered with gymnasium under versioned ``rlcourse/`` ids.

Entry points are strings, so a module is imported only when its environment is made.
Every environment here passes ``gymnasium.utils.env_checker.check_env`` and a same-seed
determinism test (``tests/test_envs.py``).
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

# id -> (entry point, max_episode_steps or None, default kwargs)
ENVIRONMENTS: dict[str, tuple[str, int | None, dict]] = {
    "rlcourse/GridWorld-v0": ("rlcourse.envs.gridworld:GridWorldEnv", 100, {}),
    "rlcourse/MultiGoal-v0": ("rlcourse.envs.multigoal:MultiGoalEnv", 30, {}),
    "rlcourse/PointMass-v0": ("rlcourse.envs.pointmass:PointMassEnv", 100, {}),
    "rlcourse/FourRooms-v0": ("rlcourse.envs.four_rooms:FourRoomsEnv", None, {}),
    "rlcourse/BitFlip-v0": ("rlcourse.envs.bitflip:BitFlipEnv", None, {}),
    "rlcourse/GoalReacher-v0": ("rlcourse.envs.goal_reacher:GoalReacherEnv", 50, {}),
    "rlcourse/ShadowGrid-v0": ("rlcourse.envs.shadow_grid:ShadowGridEnv", 100, {}),
}

for _id, (_entry, _steps, _kwargs) in ENVIRONMENTS.items():
    if _id not in registry:
        register(id=_id, entry_point=_entry, max_episode_steps=_steps, kwargs=_kwargs)
