"""Parts 1-2: the TD target, the factored value, the semi-gradient policy-evaluation loss and the
distillation loss, against closed forms, numpy forward passes, torch autograd on rebuilt networks
and brute force."""

import numpy as np
import torch

from autograder.api import StudentError, graded

from .references import mlp_forward


@graded(points=2, visibility="visible")
def test_td_target(sub, grade):
    """td_target: r + gamma (1 - terminated) V(s'); bootstraps through a truncation"""
    r = np.array([0.0, 1.0, 0.5, 0.0, 1.0])
    v = np.array([0.8, 0.7, -0.2, 0.4, 0.3])
    term = np.array([0.0, 1.0, 0.0, 0.0, 1.0])
    trunc = np.array([0.0, 0.0, 1.0, 1.0, 0.0])
    got = grade.array(sub.probe("call_torch", "features.td_target", r, v, term, trunc, 0.9), shape=(5,),
                      name="td_target")
    want = np.array([0.72, 1.0, 0.32, 0.36, 1.0])  # worked out by hand
    hint = ""
    if np.allclose(got, r + 0.9 * v):
        hint = " (a terminal s' must not bootstrap: its future is worth 0)"
    elif np.allclose(got, r + 0.9 * (1 - np.maximum(term, trunc)) * v):
        hint = (" (a time-limit truncation is not a terminal state: s' is an ordinary state whose value the target "
                "still needs; only terminated stops the bootstrap)")
    grade.part(2, np.allclose(got, want), f"expected {want.tolist()}, got {np.round(got, 4).tolist()}{hint}")


@graded(points=2, visibility="visible")
def test_factored_value(sub, grade):
    """factored_value: f(psi ⊙ w) against a numpy forward pass of the head"""
    try:
        out = sub.probe("factored_value_case", seed=0)
    except StudentError as err:
        hint = ""
        if "shape" in str(err) or "size" in str(err) or "mat" in str(err):
            hint = (" (a shape mismatch in the head usually means psi and w were concatenated: the head takes "
                    "d inputs, the elementwise product psi * w)")
        grade.fail(f"factored_value raised: {err}{hint}")
    got = grade.array(out["value"], shape=(6,), name="factored_value (one value per row, squeeze the last axis)")
    want = _head(out)
    hint = ""
    if np.allclose(got, _head(out, out["psi"] + out["w"])):
        hint = " (psi + w: the features and the task embedding meet by an elementwise product)"
    grade.part(2, np.allclose(got, want, atol=1e-8), f"f(psi ⊙ w) is off{hint}")


def _head(out, x=None):
    x = out["psi"] * out["w"] if x is None else x
    weights = {f"h.{k}": v for k, v in out["head"].items()}
    return mlp_forward(weights, "h", x)[:, 0]


def _net(weights, dims):
    """Rebuild the given FactoredValue (psi: 1 hidden layer of 12, head: 1 hidden layer of 6) in torch."""
    obs_dim, n_tasks, embed = dims
    ps = {k: torch.tensor(v, dtype=torch.float64, requires_grad=True) for k, v in weights.items()}

    def value(obs, task):
        h = torch.relu(obs @ ps["psi.0.weight"].T + ps["psi.0.bias"]) @ ps["psi.2.weight"].T + ps["psi.2.bias"]
        w = torch.nn.functional.one_hot(task, n_tasks).double() @ ps["task.weight"].T + ps["task.bias"]
        x = h * w
        return (torch.relu(x @ ps["head.0.weight"].T + ps["head.0.bias"]) @ ps["head.2.weight"].T
                + ps["head.2.bias"])[:, 0]

    return ps, value


def _reference_grads(out, gamma, semi=True, half=True, stop_on_truncation=False):
    ps, value = _net(out["weights"], out["dims"])
    b = {k: torch.as_tensor(np.asarray(v)) for k, v in out["batch"].items()}
    task = b["task"].long()
    v = value(b["obs"].double(), task)
    nv = value(b["next_obs"].double(), task)
    if semi:
        nv = nv.detach()
    stop = b["terminated"] + (b["truncated"] if stop_on_truncation else 0)
    y = b["reward"] + gamma * (1 - stop) * nv
    loss = ((v - y) ** 2).mean() * (0.5 if half else 1.0)
    loss.backward()
    return float(loss), {k: p.grad.numpy() for k, p in ps.items()}


@graded(points=3, visibility="visible")
def test_policy_evaluation_loss(sub, grade):
    """policy_evaluation_loss: 0.5 mean (V(s,i) - y)^2 with the target held fixed (semi-gradient TD, Alg. 2)"""
    out = sub.probe("policy_evaluation_case", seed=0, gamma=0.9)
    loss, grads = _reference_grads(out, 0.9)
    got = {k: np.asarray(v) for k, v in out["grads"].items()}
    grade.check(set(got) == set(grads), f"unexpected parameters {sorted(got)}")
    same = all(np.allclose(got[k], grads[k], atol=1e-8) for k in grads)
    grade.part(1, np.isclose(out["loss"], loss, rtol=1e-7), f"the loss is {out['loss']:.6f}, expected {loss:.6f} "
               "(0.5 * mean over the batch of (V(s, i) - y)^2)")
    hint = ""
    if all(np.allclose(got[k], _reference_grads(out, 0.9, semi=False)[1][k], atol=1e-8) for k in grads):
        hint = (": the gradient also flows through V(s', i) in the target (full gradient). TD is a semi-gradient "
                "method: compute the target under torch.no_grad() (or detach it)")
    elif all(np.allclose(got[k], 2 * grads[k], atol=1e-8) for k in grads):
        hint = ": it is twice the expected gradient (mean of (V - y)^2 without the 0.5)"
    elif all(np.allclose(got[k], _reference_grads(out, 0.9, stop_on_truncation=True)[1][k], atol=1e-8)
             for k in grads):
        hint = ": the target stops at truncations; only terminated ends the bootstrap"
    grade.part(2, same, f"the gradients are not those of the semi-gradient TD update delta * grad V(s, i){hint}")


@graded(points=3, visibility="visible")
def test_distillation_loss(sub, grade):
    """distillation_loss: ||d(e(s)) - psi(s)||^2 + l1 ||e(s)||_1 by brute force; psi gets no gradient"""
    out = sub.probe("distillation_case", seed=0)
    obs, l1 = out["obs"], out["l1"]
    psi = mlp_forward({f"p.{k}": v for k, v in out["psi"].items()}, "p", obs)
    d = out["distilled"]
    code = mlp_forward({k: v for k, v in d.items() if k.startswith("encoder.")}, "encoder", obs)
    recon = code @ d["decoder.weight"].T + d["decoder.bias"]
    terms = [sum((recon[b, j] - psi[b, j]) ** 2 for j in range(psi.shape[1]))
             + l1 * sum(abs(code[b, j]) for j in range(code.shape[1])) for b in range(len(obs))]
    want = float(np.mean(terms))
    got = grade.scalar(out["loss"], name="distillation_loss")
    hint = ""
    sq = np.mean(((recon - psi) ** 2).sum(1))
    if np.isclose(got, sq):
        hint = " (the L1 penalty on the bottleneck activations is missing)"
    elif np.isclose(got, np.mean((recon - psi) ** 2) + l1 * np.mean(np.abs(code))):
        hint = (" (sum the squared error over the output dimensions and |e(s)| over the bottleneck, then average "
                "over the batch)")
    elif np.isclose(got, ((recon - psi) ** 2).sum() + l1 * np.abs(code).sum()):
        hint = " (average over the batch, do not sum)"
    grade.part(2, np.isclose(got, want, rtol=1e-7), f"distillation_loss = {got:.6f}, expected {want:.6f}{hint}")
    unchanged = all(np.array_equal(out["psi"][k], out["psi_after"][k]) for k in out["psi"])
    grade.part(1, unchanged and not out["psi_grad"],
               "psi (the teacher) received a gradient and moved during an optimiser step: compute psi(s) under "
               "torch.no_grad() or detach it; only the encoder and decoder learn in distillation")


@graded(points=2, visibility="hidden")
def test_features_math_other_inputs(sub, grade):
    """td_target, policy_evaluation_loss and distillation_loss on other seeds, gamma and l1"""
    rng = np.random.default_rng(11)
    r, v = rng.normal(size=20), rng.normal(size=20)
    term = (rng.random(20) < 0.3).astype(float)
    trunc = (rng.random(20) < 0.3).astype(float) * (1 - term)
    got = grade.array(sub.probe("call_torch", "features.td_target", r, v, term, trunc, 0.97), shape=(20,),
                      name="td_target")
    grade.part(1, np.allclose(got, [r[i] + (0.0 if term[i] else 0.97 * v[i]) for i in range(20)]),
               "td_target is off on random transitions (truncations bootstrap, terminations do not)")
    out = sub.probe("policy_evaluation_case", seed=5, batch=16, gamma=0.8)
    loss, grads = _reference_grads(out, 0.8)
    d = sub.probe("distillation_case", seed=3, batch=5, l1=0.3)
    psi = mlp_forward({f"p.{k}": w for k, w in d["psi"].items()}, "p", d["obs"])
    code = mlp_forward({k: w for k, w in d["distilled"].items() if k.startswith("encoder.")}, "encoder", d["obs"])
    recon = code @ d["distilled"]["decoder.weight"].T + d["distilled"]["decoder.bias"]
    want = np.mean(((recon - psi) ** 2).sum(1) + 0.3 * np.abs(code).sum(1))
    grade.part(1, np.isclose(out["loss"], loss) and all(np.allclose(out["grads"][k], grads[k]) for k in grads)
               and np.isclose(d["loss"], want),
               "policy_evaluation_loss or distillation_loss is off for another seed, gamma or l1")
