"""Graded tests of hw4_dads (numpy and torch; the course's RunningNorm and network helpers)."""

from autograder.sandbox import SandboxConfig

SANDBOX = SandboxConfig(
    preimport=(
        "numpy",
        "torch",
        "torch.distributions",
        "rlcourse",
        "rlcourse.nets",
        "rlcourse.normalization",
    ),
    timeout_s=30,
    memory_mb=4096,
)
