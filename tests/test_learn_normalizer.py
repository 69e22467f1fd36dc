"""Running observation normalizer vs NumPy mean/var; the parallel merge formula."""

from __future__ import annotations

import numpy as np
import torch

from dexplore.learn.normalizer import EmpiricalNormalizer


def _data(seed: int, sizes=(7, 1, 30, 12)):
    rng = np.random.default_rng(seed)
    # large offset: a naive sum-of-squares variance would lose digits here
    return [rng.normal(1e4, 3.0, size=(n, 4)) * np.array([1.0, 0.1, 10.0, 1.0]) for n in sizes]


def test_running_stats_match_numpy():
    norm = EmpiricalNormalizer(4)
    batches = _data(0)
    for b in batches:
        norm.update(torch.tensor(b, dtype=torch.float32))
    allx = np.concatenate([b.astype(np.float32).astype(np.float64) for b in batches])
    assert norm.count.item() == len(allx)
    np.testing.assert_allclose(norm.mean.numpy(), allx.mean(0), rtol=1e-12)
    np.testing.assert_allclose(norm.var.numpy(), allx.var(0), rtol=1e-9)
    x = torch.tensor(batches[0], dtype=torch.float32)
    expected = (batches[0].astype(np.float32) - allx.mean(0)) / np.sqrt(allx.var(0) + 1e-8)
    np.testing.assert_allclose(norm(x).numpy(), np.clip(expected, -10, 10), rtol=1e-3, atol=1e-3)


def test_merge_formula_equals_one_pass():
    a, b, whole = EmpiricalNormalizer(4), EmpiricalNormalizer(4), EmpiricalNormalizer(4)
    xa, xb = _data(1, (40,))[0], _data(2, (9,))[0]
    a.update(torch.tensor(xa))
    b.update(torch.tensor(xb))
    whole.update(torch.tensor(np.concatenate([xa, xb])))
    a.merge_(b.count, b.mean, b.m2)
    torch.testing.assert_close(a.count, whole.count)
    torch.testing.assert_close(a.mean, whole.mean, rtol=1e-12, atol=0)
    torch.testing.assert_close(a.m2, whole.m2, rtol=1e-9, atol=0)


def test_empty_and_disabled():
    norm = EmpiricalNormalizer(2)
    x = torch.tensor([[3.0, -4.0]])
    torch.testing.assert_close(norm(x), x / (1 + 1e-8) ** 0.5)  # before any sample: mean 0, var 1
    norm.update(torch.zeros(0, 2))
    assert norm.count.item() == 0
    off = EmpiricalNormalizer(2, enabled=False)
    off.update(torch.randn(5, 2))
    out = off(x)
    assert off.count.item() == 0 and torch.equal(out, x) and out.data_ptr() != x.data_ptr()


def test_state_dict_round_trip():
    a, b = EmpiricalNormalizer(4), EmpiricalNormalizer(4)
    a.update(torch.tensor(_data(3, (11,))[0]))
    b.load_state_dict(a.state_dict())
    assert all(torch.equal(a.state_dict()[k], b.state_dict()[k]) for k in ("count", "mean", "m2"))


def test_denormalize_inverts_the_unclipped_map():
    norm = EmpiricalNormalizer(1, clip=None)
    norm.update(torch.tensor([[40.0], [80.0], [60.0], [100.0]], dtype=torch.float64))
    # mean 70, population variance 500: a return of 170 is 100 / sqrt(500) = 4.47 std away
    y = norm(torch.tensor([[170.0], [70.0]]))
    torch.testing.assert_close(y, torch.tensor([[100.0 / 500**0.5], [0.0]]))
    torch.testing.assert_close(norm.denormalize(y), torch.tensor([[170.0], [70.0]]))
    clipped = EmpiricalNormalizer(1, clip=2.0)
    clipped.load_state_dict(norm.state_dict())
    assert float(clipped(torch.tensor([[170.0]]))) == 2.0  # the default normalizer clips; clip=None does not
    off = EmpiricalNormalizer(1, enabled=False)
    x = torch.tensor([[3.0]])
    assert torch.equal(off.denormalize(x), x) and off.denormalize(x).data_ptr() != x.data_ptr()
