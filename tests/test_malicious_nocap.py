"""The hostile submissions of ``test_malicious.py`` against root without CAP_SYS_ADMIN (Docker's default
capabilities, the usual grading container), in secure mode: no mount namespace but through a user
namespace, into which the child's dedicated uid is mapped (its new root, a tmpfs work folder, the run
folder read-only by mount), held by Landlock, seccomp and the rlimits. Every case, as in the other two
modes (root: ``test_malicious.py``; uid 65534: ``test_malicious_unprivileged.py``)."""

from __future__ import annotations

import shutil

import pytest

from tests.gradelib import REPO, root_only
from tests.test_malicious import CASES, IS_ROOT, attack

pytestmark = pytest.mark.integration  # grades or releases end to end: `make test`, not `make test-fast`


@pytest.mark.parametrize("case", CASES)
def test_malicious_submission_scores_zero_without_cap_sys_admin(case):
    if not IS_ROOT or not shutil.which("setpriv"):
        root_only("root without CAP_SYS_ADMIN is made by root with setpriv")
    attack(case, "root-nocap", REPO)
