"""Shared library of the course: environments, agents, buffers, seeding, logging and plotting.

Every assignment imports from here; nothing in it is a student exercise. Importing the package
registers the course's environments with gymnasium (ids ``rlcourse/<Name>-v<k>``).
"""

from rlcourse import envs as envs  # noqa: F401  (registers the environments)
from rlcourse.seeding import seed_everything

__all__ = ["seed_everything"]
