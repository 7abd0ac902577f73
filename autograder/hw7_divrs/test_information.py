"""Part 4: the exact mutual information of a joint table and the skill-feature joint, by brute force."""

import math

import numpy as np

from autograder.api import graded


def _brute_mi(joint):
    px = [sum(row) for row in joint]
    py = [sum(joint[i][j] for i in range(len(joint))) for j in range(len(joint[0]))]
    return sum(p * math.log(p / (px[i] * py[j])) for i, row in enumerate(joint) for j, p in enumerate(row) if p > 0)


@graded(points=2, visibility="visible")
def test_mutual_information(sub, grade):
    """mutual_information: brute force, independence gives 0, a perfect code gives log K, zero cells are fine"""
    rng = np.random.default_rng(0)
    joint = rng.dirichlet(np.ones(12)).reshape(3, 4)
    joint[0, 1] = 0.0
    joint /= joint.sum()
    got = grade.scalar(sub.call("information.mutual_information", joint), name="mutual_information")
    want = _brute_mi(joint.tolist())
    hint = ""
    if np.isclose(got, want / math.log(2)):
        hint = " (use natural logarithms: nats, not bits)"
    grade.part(1, np.isclose(got, want, rtol=1e-9), f"I = {got:.6f}, expected {want:.6f}{hint}")
    indep = np.outer([0.2, 0.8], [0.1, 0.6, 0.3])
    perfect = np.diag(np.full(4, 0.25))
    a = grade.scalar(sub.call("information.mutual_information", indep), name="I of an independent table")
    b = grade.scalar(sub.call("information.mutual_information", perfect), name="I of a diagonal table (0 log 0!)")
    grade.part(1, np.isclose(a, 0.0, atol=1e-12) and np.isclose(b, math.log(4)),
               f"an independent table has I = 0 (got {a:.4g}) and a diagonal K = 4 table I = log 4 (got {b:.4g}); "
               "skip the cells with p = 0")


@graded(points=2, visibility="visible")
def test_skill_feature_joint(sub, grade):
    """skill_feature_joint: p(z, u) = p(z) sum over states with label u of d_z(s)"""
    rng = np.random.default_rng(1)
    k, s, n = 3, 10, 4
    visit = rng.dirichlet(np.ones(s), size=k)
    prior = np.array([0.5, 0.25, 0.25])
    labels = rng.integers(n, size=s)
    labels[:n] = np.arange(n)
    got = grade.array(sub.call("information.skill_feature_joint", visit, prior, labels, n), shape=(k, n),
                      name="skill_feature_joint")
    want = np.zeros((k, n))
    for z in range(k):
        for st in range(s):
            want[z, labels[st]] += prior[z] * visit[z, st]
    hint = ""
    if np.allclose(got, want / prior[:, None]):
        hint = " (multiply by p(z): the rows of the joint sum to p(z), not 1)"
    grade.part(2, np.allclose(got, want), f"the joint is off{hint}")


@graded(points=1, visibility="hidden")
def test_information_other_tables(sub, grade):
    """mutual_information and skill_feature_joint on larger random tables"""
    rng = np.random.default_rng(7)
    ok = True
    for shape in ((8, 25), (2, 2), (5, 81)):
        joint = rng.dirichlet(np.full(shape[0] * shape[1], 0.3)).reshape(shape)
        joint[joint < 1e-3] = 0.0
        joint /= joint.sum()
        got = grade.scalar(sub.call("information.mutual_information", joint), name="mutual_information")
        ok &= bool(np.isclose(got, _brute_mi(joint.tolist()), rtol=1e-9))
    visit = rng.dirichlet(np.ones(30), size=6)
    labels = rng.integers(7, size=30)
    got = grade.array(sub.call("information.skill_feature_joint", visit, np.full(6, 1 / 6), labels, 9),
                      shape=(6, 9), name="skill_feature_joint with unused labels")
    want = np.stack([np.bincount(labels, weights=visit[z], minlength=9) for z in range(6)]) / 6
    grade.check(ok and np.allclose(got, want), "mutual_information or skill_feature_joint is off on other tables")
