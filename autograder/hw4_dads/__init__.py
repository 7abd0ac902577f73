"""Graded tests of hw4_dads (numpy and torch; the course's RunningNorm and network helpers)."""

from autograder.sandbox import SandboxConfig

SANDBOX = SandboxConfig(
    preimport=(
        "numpy",
        "torch",
        "torch.distributions",
        "torch._dynamo",  # the first optimizer in a process imports it: seconds, so once in the fork server
        "rlcourse",
        "rlcourse.nets",
        "rlcourse.normalization",
    ),
    timeout_s=30,
    memory_mb=4096,
)
