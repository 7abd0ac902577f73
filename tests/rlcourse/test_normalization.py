"""RunningNorm: exact running statistics however the data is split, the refresh schedule, the
affine map both ways (numpy and torch), an empty input, and its state in a state_dict."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rlcourse.normalization import RunningNorm


def _data(n: int = 200, d: int = 3, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, d)) * np.array([0.1, 2.0, 30.0])[:d] + np.array([5.0, -1.0, 0.0])[:d]


@pytest.mark.parametrize("chunks", [[200], [1] * 200, [7, 50, 1, 142]])
def test_statistics_are_exact_however_the_data_is_split(chunks):
    x = _data()
    norm = RunningNorm(3, refresh_every=1)
    start = 0
    for c in chunks:
        norm.update(x[start : start + c])
        start += c
    assert float(norm.count) == 200
    np.testing.assert_allclose(norm.running_mean.numpy(), x.mean(0), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(norm.running_var.numpy(), x.var(0), rtol=1e-10)
    np.testing.assert_allclose(norm.mean.numpy(), x.mean(0), rtol=1e-12, atol=1e-12)  # refreshed every update


def test_snapshot_refreshes_on_the_first_and_every_nth_update():
    x = _data(12)
    norm = RunningNorm(3, refresh_every=3)
    np.testing.assert_array_equal(norm.mean.numpy(), 0.0)  # identity before any data
    np.testing.assert_array_equal(norm.var.numpy(), 1.0)
    seen_means = []
    for i in range(6):
        norm.update(x[2 * i : 2 * i + 2])
        seen_means.append(norm.mean.numpy().copy())
    # refreshed after updates 1 and 4 (rows 0:2 and 0:8); unchanged in between
    np.testing.assert_allclose(seen_means[0], x[:2].mean(0))
    np.testing.assert_allclose(seen_means[1], seen_means[0])
    np.testing.assert_allclose(seen_means[2], seen_means[0])
    np.testing.assert_allclose(seen_means[3], x[:8].mean(0))
    np.testing.assert_allclose(seen_means[5], x[:8].mean(0))
    np.testing.assert_allclose(norm.running_mean.numpy(), x.mean(0))  # the running statistics move every time
    norm.refresh()
    np.testing.assert_allclose(norm.mean.numpy(), x.mean(0))


def test_normalize_and_denormalize_numpy_and_torch():
    x = _data()
    norm = RunningNorm(3)
    norm.update(x)
    y = norm.normalize(x.astype(np.float32))
    assert isinstance(y, np.ndarray) and y.dtype == np.float32
    np.testing.assert_allclose(y.mean(0), 0.0, atol=1e-4)
    np.testing.assert_allclose(y.std(0), 1.0, atol=1e-4)
    np.testing.assert_allclose(norm.denormalize(norm.normalize(x)), x, rtol=1e-12)
    xt = torch.tensor(x[:5], dtype=torch.float32, requires_grad=True)
    yt = norm.normalize(xt)
    assert isinstance(yt, torch.Tensor) and yt.dtype == torch.float32
    yt.sum().backward()  # differentiable in x, the statistics are constants
    np.testing.assert_allclose(xt.grad.numpy()[0], 1.0 / np.sqrt(x.var(0) + norm.eps), rtol=1e-5)
    assert not norm.mean.requires_grad and not list(norm.parameters())


def test_constant_dimension_and_empty_input():
    norm = RunningNorm(2, eps=1e-6)
    norm.update(np.tile([[3.0, 1.0]], (10, 1)))
    out = norm.normalize(np.array([[3.0, 2.0]]))
    assert np.all(np.isfinite(out)) and out[0, 0] == 0.0 and np.isclose(out[0, 1], 1.0 / np.sqrt(1e-6))
    empty = RunningNorm(0)
    empty.update(np.zeros((4, 0)))
    assert empty.normalize(np.zeros((4, 0))).shape == (4, 0)
    assert empty.normalize(torch.zeros(4, 0)).shape == (4, 0)


def test_state_dict_round_trip():
    x = _data()
    a = RunningNorm(3, refresh_every=5)
    for i in range(7):
        a.update(x[i * 20 : (i + 1) * 20])
    state = a.state_dict()
    assert set(state) == {"count", "running_mean", "running_var", "mean", "var", "updates"}
    b = RunningNorm(3, refresh_every=5)
    b.load_state_dict(state, strict=True)
    np.testing.assert_array_equal(a.normalize(x), b.normalize(x))
    a.update(x[140:160])
    b.update(x[140:160])  # the schedule continues where it was
    np.testing.assert_array_equal(a.mean.numpy(), b.mean.numpy())
    with pytest.raises(RuntimeError):
        RunningNorm(4).load_state_dict(state)


def test_bad_input_is_a_clear_error():
    norm = RunningNorm(3)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        norm.update(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="NaN"):
        norm.update(np.array([[np.nan, 0.0, 0.0]]))
    for kwargs in ({"dim": -1}, {"dim": 2, "refresh_every": 0}, {"dim": 2, "eps": 0.0}):
        with pytest.raises(ValueError):
            RunningNorm(**kwargs)
    norm.update(np.zeros(3))  # one row as a vector is fine
    assert float(norm.count) == 1
