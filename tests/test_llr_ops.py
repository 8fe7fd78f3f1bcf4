"""The LLR's pure operations (llr_ops) against independent references: brute-force kNN, the
ridge normal equations, a per-row diagnostics formula, and row writes by hand."""

import math

import numpy as np
import pytest
import torch

from dynamlac_torch import llr_ops as ops

F64 = torch.float64


def test_knn_matches_brute_force_with_partly_filled_memories():
    g = torch.Generator().manual_seed(0)
    B, N, M, n, k = 3, 12, 4, 2, 5
    inputs = torch.randn(B, N, n, generator=g, dtype=F64)
    q = torch.randn(B, M, n, generator=g, dtype=F64)
    count = torch.tensor([12, 3, 9])
    dist, idx, valid, k_eff = ops.knn(q, inputs, k, count, min_samples=2)
    assert k_eff.tolist() == [5, 3, 5]
    for b in range(B):
        for m in range(M):
            d = np.linalg.norm(inputs[b, : count[b]].numpy() - q[b, m].numpy(), axis=1)
            order = np.argsort(d, kind="stable")[: k_eff[b]]
            assert idx[b, m, : k_eff[b]].tolist() == order.tolist()
            np.testing.assert_allclose(dist[b, m, : k_eff[b]].numpy(), d[order], rtol=0, atol=0)
            assert valid[b, m].tolist() == [i < k_eff[b] for i in range(k)]
            assert all(math.isinf(x) for x in dist[b, m, k_eff[b] :].tolist())
    # A memory at or below min_samples answers nothing.
    _, _, valid, k_eff = ops.knn(q, inputs, k, torch.tensor([2, 12, 12]), min_samples=2)
    assert k_eff.tolist() == [0, 5, 5] and not bool(valid[0].any())
    # count=None: every row filled (the ready state), valid/k_eff left to the caller.
    dist_all, idx_all, v, ke = ops.knn(q, inputs, k)
    assert v is None and ke is None
    assert torch.equal(idx_all, ops.knn(q, inputs, k, torch.full((B,), N))[1])


def test_stale_knn_selects_by_the_snapshot_and_measures_the_current_rows():
    inputs = torch.tensor([[[0.0], [1.0], [2.0], [9.0]]], dtype=F64)
    snapshot = torch.tensor([[[0.0], [5.0], [2.0], [0.0]]], dtype=F64)  # row 1 moved since
    q = torch.tensor([[[4.9]]], dtype=F64)
    dist, idx, valid, k_eff = ops.stale_knn(
        q, inputs, snapshot, 2, torch.tensor([4]), torch.tensor([3]), min_samples=0
    )
    # Selected: row 1 (at 5.0 in the snapshot) and row 2; row 3 is not in the snapshot yet.
    assert idx[0, 0].tolist() == [1, 2] and k_eff.tolist() == [2]
    np.testing.assert_allclose(dist[0, 0].numpy(), [3.9, 2.9], atol=1e-15)  # current rows


def test_ridge_fit_solves_the_normal_equations():
    g = torch.Generator().manual_seed(1)
    xk = torch.randn(2, 3, 10, 2, generator=g, dtype=F64)
    yk = torch.randn(2, 3, 10, 2, generator=g, dtype=F64)
    w = torch.rand(2, 3, 10, generator=g, dtype=F64)
    lam = 1e-3
    beta, a, b = ops.ridge_fit(xk, yk, w, lam)
    a_np = np.concatenate([xk.numpy(), np.ones((2, 3, 10, 1))], -1) * w.numpy()[..., None]
    b_np = yk.numpy() * w.numpy()[..., None]
    want = np.linalg.solve(
        np.swapaxes(a_np, -1, -2) @ a_np + lam * np.eye(3), np.swapaxes(a_np, -1, -2) @ b_np
    )
    np.testing.assert_allclose(beta.numpy(), want, atol=1e-10)
    np.testing.assert_allclose(a.numpy(), a_np, atol=0)
    # Unit weights (w=None) equal all-ones weights.
    b1, _, _ = ops.ridge_fit(xk, yk, None, lam)
    b2, _, _ = ops.ridge_fit(xk, yk, torch.ones_like(w), lam)
    torch.testing.assert_close(b1, b2, rtol=0, atol=1e-13)


def test_fit_diagnostics_formula():
    g = torch.Generator().manual_seed(2)
    k, n = 8, 2
    xk = torch.randn(1, 1, k, n, generator=g, dtype=F64)
    yk = torch.randn(1, 1, k, 1, generator=g, dtype=F64)
    dist = torch.rand(1, 1, k, generator=g, dtype=F64)
    valid = torch.ones(1, 1, k, dtype=torch.bool)
    w = ops.gaussian_weights(dist, valid, 0.01)
    lam = 1e-6
    beta, a, b = ops.ridge_fit(xk, yk, w, lam)
    var, mean_d = ops.fit_diagnostics(a, b, w, beta, dist, valid, torch.tensor([k]), lam)
    A, Bm, W = a[0, 0].numpy(), b[0, 0].numpy(), w[0, 0].numpy()
    rss = ((A @ beta[0, 0].numpy() - Bm) ** 2).sum()
    hat = A @ np.linalg.inv(A.T @ A + lam * np.eye(n + 1)) @ A.T
    p_eff = float((W**2 * np.diag(hat)).sum())
    np.testing.assert_allclose(var[0, 0, 0].item(), rss / ((W**2).sum() - p_eff), rtol=1e-10)
    np.testing.assert_allclose(mean_d.item(), dist.mean().item(), rtol=1e-14)
    # A memory that does not answer (k_eff = 0): +inf for both.
    var0, mean0 = ops.fit_diagnostics(a, b, w, beta, dist, valid, torch.tensor([0]), lam)
    assert math.isinf(var0.item()) and math.isinf(mean0.item())


def test_gaussian_weights_by_hand():
    dist = torch.tensor([[0.0, 1.0, 2.0, 7.0]], dtype=F64)
    valid = torch.tensor([[True, True, True, False]])
    w = ops.gaussian_weights(dist, valid, 0.5)
    h = 2.5  # max valid distance + offset
    want = [math.exp(-0.5 * (d / h) ** 2) for d in (0.0, 1.0, 2.0)] + [0.0]
    np.testing.assert_allclose(w[0].numpy(), want, rtol=1e-15)


def test_gather_and_scatter_rows():
    buf = torch.arange(12, dtype=F64).reshape(2, 3, 2)
    idx = torch.tensor([[2, 0], [1, 1]])
    assert ops.gather_rows(buf, idx).tolist() == [[[4, 5], [0, 1]], [[8, 9], [8, 9]]]
    vals = torch.full((2, 2, 2), -1.0, dtype=F64)
    vals[0, 1] = -2.0
    valid = torch.tensor([[True, False], [False, False]])
    out = buf.clone()
    ops.scatter_rows(out, idx, valid, vals)
    # Learner 0: row 2 written, row 0 (invalid entry) untouched; learner 1: nothing written.
    assert out[0].tolist() == [[0, 1], [2, 3], [-1, -1]]
    assert torch.equal(out[1], buf[1])
    ops.scatter_rows(out, idx, None, vals)  # no mask: every entry written
    assert out[0, 0].tolist() == [-2, -2] and out[1, 1].tolist() == [-1, -1]


def test_check_bounds_names_the_fields():
    with pytest.raises(ValueError, match="^low and high must be finite with low <= high"):
        ops.check_bounds(1.0, -1.0)
    with pytest.raises(ValueError, match="^low and high must be finite"):
        ops.check_bounds(-math.inf, 0.0)


def test_fit_diagnostics_of_a_singular_fit_is_untrusted_not_an_error():
    """AᵀA + λI singular (here: λ = 0 and two identical rows): the variance is +inf, which the
    trust test rejects, instead of a LinAlgError. Found by the fuzz test at 1e5-scale inputs with
    k = 2 < n + 1, where the ridge is lost in float64."""
    xk = torch.tensor([[[[1.0, -2.0, 3.0], [1.0, -2.0, 3.0]]]], dtype=F64)
    yk = torch.tensor([[[[1.0], [2.0]]]], dtype=F64)
    dist = torch.tensor([[[1.0, 2.0]]], dtype=F64)
    valid = torch.ones(1, 1, 2, dtype=torch.bool)
    a = torch.cat([xk, torch.ones(1, 1, 2, 1, dtype=F64)], -1)
    beta = torch.zeros(1, 1, 4, 1, dtype=F64)
    var, mean_d = ops.fit_diagnostics(a, yk, None, beta, dist, valid, torch.tensor([2]), 0.0)
    assert math.isinf(var.item()) and mean_d.item() == 1.5
