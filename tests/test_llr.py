"""LLR memory against an independent NumPy implementation (plain loops, float64), spec §5.8."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from dynamlac_torch import LLR
from dynamlac_torch.approximators import Actor
from dynamlac_torch.params import LearnerParams

F64 = torch.float64


# ---------------------------------------------------------------------------------------------
# Independent reference: one learner, plain loops over neighbours, normal equations.
# ---------------------------------------------------------------------------------------------
class RefLLR:
    def __init__(
        self, N, n, l, k, weighting="uniform", smoothing="simultaneous", ridge=1e-6, offset=0.01
    ):
        self.X = np.zeros((N, n))
        self.Y = np.zeros((N, l))
        self.rel = np.zeros(N)
        self.count = 0
        self.N, self.n, self.l, self.k = N, n, l, k
        self.weighting, self.smoothing, self.ridge, self.offset = (
            weighting,
            smoothing,
            ridge,
            offset,
        )

    def knn(self, q):
        if self.count <= 4 * self.n:
            return []
        d = [np.sqrt(((self.X[i] - q) ** 2).sum()) for i in range(self.count)]
        order = sorted(range(self.count), key=lambda i: d[i])
        return order[: min(self.k, self.count)]

    def weights(self, rows, centre):
        d = np.array([np.sqrt(((self.X[i] - centre) ** 2).sum()) for i in rows])
        if self.weighting == "uniform":
            return np.ones(len(rows)), d
        h = d.max() + self.offset
        return np.sqrt(np.exp(-((d / h) ** 2))), d

    def fit(self, rows, centre):
        w, d = self.weights(rows, centre)
        A = np.array([np.append(self.X[i], 1.0) * w[j] for j, i in enumerate(rows)])
        Bm = np.array([self.Y[i] * w[j] for j, i in enumerate(rows)])
        M = A.T @ A + self.ridge * np.eye(self.n + 1)
        beta = np.linalg.solve(M, A.T @ Bm)
        return beta, A, Bm, w, d, M

    def query(self, q):
        rows = self.knn(q)
        if not rows:
            return dict(
                value=np.zeros(self.l),
                slopes=np.zeros((self.l, self.n)),
                rows=[],
                variance=np.full(self.l, np.inf),
                mean_distance=np.inf,
            )
        beta, A, Bm, w, d, M = self.fit(rows, q)
        value = np.append(q, 1.0) @ beta
        R = A @ beta - Bm
        n_eff = (w**2).sum()
        Minv = np.linalg.inv(M)
        p_eff = sum(w[i] ** 2 * A[i] @ Minv @ A[i] for i in range(len(rows)))
        den = n_eff - p_eff
        var = (R**2).sum(0) / den if den > 0 else np.full(self.l, np.inf)
        return dict(
            value=value, slopes=beta[: self.n].T, rows=rows, variance=var, mean_distance=d.mean()
        )

    def insert(self, x, y):
        K = self.knn(x)
        if K:
            if self.smoothing == "simultaneous":
                new = {}
                for j in K:
                    beta = self.fit(K, x if self.weighting == "uniform" else self.X[j])[0]
                    new[j] = np.append(self.X[j], 1.0) @ beta
                for j in K:
                    self.Y[j] = new[j]
            else:
                for j in sorted(K):
                    beta = self.fit(K, x if self.weighting == "uniform" else self.X[j])[0]
                    self.Y[j] = np.append(self.X[j], 1.0) @ beta
            for j in K:
                self.rel[j] = np.mean([np.sqrt(((self.X[j] - self.X[m]) ** 2).sum()) for m in K])
            rel = np.mean([np.sqrt(((x - self.X[m]) ** 2).sum()) for m in K])
        else:
            rel = 0.0
        if self.count < self.N:
            pos = self.count
            self.count += 1
        else:
            pos = int(np.argmin(self.rel))
            if rel <= self.rel[pos]:
                return -1
        self.X[pos], self.Y[pos], self.rel[pos] = x, y, rel
        return pos


def t(a):
    return torch.as_tensor(np.asarray(a), dtype=F64)


def affine_data(rng, n_samples, n, l):
    W = rng.normal(size=(l, n))
    c = rng.normal(size=l)
    X = rng.uniform(-3, 3, size=(n_samples, n))
    return X, X @ W.T + c, W, c


# ---------------------------------------------------------------------------------------------
# L1, L2: exact affine maps; too few samples answer zero.
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("weighting", ["uniform", "gaussian"])
def test_l1_affine_map_recovered(weighting):
    rng = np.random.default_rng(0)
    n, l = 3, 2
    m = LLR(1, 100, n, l, 20, weighting=weighting)
    X, Y, W, c = affine_data(rng, 60, n, l)
    m.inputs[0, :60], m.outputs[0, :60], m.count[:] = t(X), t(Y), 60
    q = t(rng.uniform(-1, 1, size=(1, 10, n)))
    r = m.query(q)
    assert torch.allclose(r.value, q @ t(W).T + t(c), atol=1e-6, rtol=0)
    assert torch.allclose(r.slopes, t(W).expand(1, 10, l, n), atol=1e-6, rtol=0)
    # Filled through insert(): smoothing refits stay on the map up to the 1e-6 ridge shrinkage.
    m2 = LLR(1, 100, n, l, 20, weighting=weighting)
    for x, y in zip(X, Y, strict=False):
        m2.insert(t(x)[None], t(y)[None])
    assert torch.allclose(m2.query(q).value, q @ t(W).T + t(c), atol=1e-5, rtol=0)


def test_l2_too_few_samples_answer_zero():
    m = LLR(2, 50, 2, 1, 5)
    for i in range(8):  # 8 = 4·n samples: still silent
        m.insert(torch.randn(2, 2, dtype=F64), torch.ones(2, 1, dtype=F64) * (i + 1))
    q = torch.randn(2, 2, dtype=F64, requires_grad=True)
    r = m.query(q, diagnostics=True)
    assert torch.equal(r.value, torch.zeros(2, 1, dtype=F64))
    assert torch.equal(r.slopes, torch.zeros(2, 1, 2, dtype=F64))
    assert not bool(r.valid.any()) and r.k_eff.tolist() == [0, 0]
    assert bool(torch.isinf(r.variance).all()) and bool(torch.isinf(r.mean_distance).all())
    (g,) = torch.autograd.grad(r.value.sum(), q)
    assert torch.equal(g, torch.zeros_like(q))
    m.insert(torch.randn(2, 2, dtype=F64), torch.ones(2, 1, dtype=F64))
    assert m.query(q).k_eff.tolist() == [5, 5]


# ---------------------------------------------------------------------------------------------
# L3, L7: kNN sets, predictions, slopes, variance, mean distance against the reference.
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("weighting", ["uniform", "gaussian"])
def test_l3_l7_query_matches_reference(weighting):
    rng = np.random.default_rng(1)
    B, N, n, l, k = 4, 40, 3, 2, 10
    counts = [5, 13, 25, 40]  # silent, k_eff = k with small count, larger, full
    m = LLR(B, N, n, l, k, weighting=weighting)
    refs = [RefLLR(N, n, l, k, weighting) for _ in range(B)]
    for b in range(B):
        X = rng.normal(size=(counts[b], n))
        Y = rng.normal(size=(counts[b], l))
        m.inputs[b, : counts[b]] = t(X)
        m.outputs[b, : counts[b]] = t(Y)
        m.count[b] = counts[b]
        refs[b].X[: counts[b]], refs[b].Y[: counts[b]], refs[b].count = X, Y, counts[b]
    q = rng.normal(size=(B, 6, n))
    r = m.query(t(q), diagnostics=True)
    for b in range(B):
        for j in range(6):
            ref = refs[b].query(q[b, j])
            got_rows = r.indices[b, j][r.valid[b, j]].tolist()
            assert sorted(got_rows) == sorted(ref["rows"])
            np.testing.assert_allclose(r.value[b, j].numpy(), ref["value"], atol=1e-10)
            np.testing.assert_allclose(r.slopes[b, j].numpy(), ref["slopes"], atol=1e-9)
            np.testing.assert_allclose(r.variance[b, j].numpy(), ref["variance"], rtol=1e-7)
            np.testing.assert_allclose(
                r.mean_distance[b, j].item(), ref["mean_distance"], rtol=1e-12
            )


def test_l3_k_eff_below_k():
    m = LLR(1, 30, 2, 1, 20)
    X = torch.randn(1, 12, 2, dtype=F64)
    m.inputs[:, :12] = X
    m.count[:] = 12
    r = m.query(torch.zeros(1, 2, dtype=F64))
    assert r.k_eff.item() == 12 and int(r.valid.sum()) == 12
    assert sorted(r.indices[0][r.valid[0]].tolist()) == list(range(12))
    assert bool(torch.isinf(r.distances[0][~r.valid[0]]).all())


def test_variance_infinite_when_denominator_not_positive():
    # Uniform weights, k_eff = n+1 = 3 points: n_eff − p_eff ≈ 0 up to the ridge → may be tiny
    # positive; with k_eff < n+1 it is ≤ 0 only through the ridge. Force it with min_samples 0.
    m = LLR(1, 10, 2, 1, 2, min_samples_factor=0)
    m.inputs[0, :2] = torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=F64)
    m.outputs[0, :2] = torch.tensor([[1.0], [2.0]], dtype=F64)
    m.count[:] = 2
    r = m.query(torch.zeros(1, 2, dtype=F64), diagnostics=True)
    ref = RefLLR(10, 2, 1, 2)
    ref.X[:2], ref.Y[:2], ref.count = m.inputs[0, :2].numpy(), m.outputs[0, :2].numpy(), 2
    # n_eff = 2, p_eff < 2 with the ridge: finite; the reference formula agrees.
    beta, A, Bm, w, d, M = ref.fit([0, 1], np.zeros(2))
    p_eff = sum(A[i] @ np.linalg.inv(M) @ A[i] for i in range(2))
    want = ((A @ beta - Bm) ** 2).sum() / (2 - p_eff)
    # 2 − p_eff cancels catastrophically (p_eff ≈ 2 − 2e-6): agree to a few digits.
    np.testing.assert_allclose(r.variance.item(), want, rtol=1e-3)
    # A learner whose memory cannot answer always reports +inf.
    m2 = LLR(1, 10, 2, 1, 2)
    assert math.isinf(m2.query(torch.zeros(1, 2, dtype=F64), diagnostics=True).variance.item())


# ---------------------------------------------------------------------------------------------
# L4: autograd slopes.
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("weighting", ["uniform", "gaussian"])
def test_l4_autograd_equals_slopes(weighting):
    torch.manual_seed(0)
    m = LLR(3, 60, 3, 2, 10, weighting=weighting)
    for _ in range(40):
        x = torch.randn(3, 3, dtype=F64)
        m.insert(x, torch.stack([torch.sin(x).sum(-1), x.prod(-1)], -1))
    q = torch.randn(3, 3, dtype=F64, requires_grad=True)
    r = m.query(q)
    for j in range(2):
        (g,) = torch.autograd.grad(r.value[:, j].sum(), q, retain_graph=True)
        assert torch.allclose(g, r.slopes[:, j, :], atol=1e-10, rtol=0)


# ---------------------------------------------------------------------------------------------
# L5, L6: insertion with smoothing, relevances, EVENLY replacement.
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("weighting", ["uniform", "gaussian"])
@pytest.mark.parametrize("smoothing", ["simultaneous", "sequential"])
def test_l5_insert_stream_matches_reference(weighting, smoothing):
    rng = np.random.default_rng(2)
    B, N, n, l, k = 2, 30, 2, 2, 6
    m = LLR(B, N, n, l, k, weighting=weighting, smoothing=smoothing)
    refs = [RefLLR(N, n, l, k, weighting, smoothing) for _ in range(B)]
    for step in range(80):
        x = rng.normal(size=(B, n))
        y = rng.normal(size=(B, l))
        pos = m.insert(t(x), t(y))
        for b in range(B):
            assert pos[b].item() == refs[b].insert(x[b], y[b]), (step, b)
    for b in range(B):
        np.testing.assert_allclose(m.outputs[b].numpy(), refs[b].Y, atol=1e-9)
        np.testing.assert_array_equal(m.inputs[b].numpy(), refs[b].X)
        np.testing.assert_allclose(m.relevance[b].numpy(), refs[b].rel, rtol=1e-12, atol=1e-15)
        assert m.count[b].item() == refs[b].count


def filled(m: LLR, rng, inserts: int) -> LLR:
    """``m`` after ``inserts`` random insertions (inputs in n dims, outputs in ℓ)."""
    for _ in range(inserts):
        m.insert(
            t(rng.normal(size=(m.batch_size, m.in_dim))),
            t(rng.normal(size=(m.batch_size, m.out_dim))),
        )
    return m


def test_l5_simultaneous_uniform_is_one_fit_and_inputs_unchanged():
    rng = np.random.default_rng(3)
    m = filled(LLR(1, 40, 2, 1, 8), rng, 20)
    x = t(rng.normal(size=(1, 2)))
    r = m.query(x)
    rows = r.indices[0][r.valid[0]]
    inputs_before = m.inputs.clone()
    m.insert(x, t([[5.0]]))
    fitted = m.inputs[0, rows] @ r.slopes[0, 0] + r.bias[0]
    assert torch.allclose(m.outputs[0, rows, 0], fitted, atol=1e-12)
    assert torch.equal(m.inputs[0, :20], inputs_before[0, :20])


@pytest.mark.parametrize("solver", ["loop", "triangular"])
def test_l5_sequential_hand_example(solver):
    """Sequential smoothing on a hand-made memory equals a plain loop in row order."""
    m = LLR(1, 12, 1, 1, 3, smoothing="sequential", smoothing_solver=solver, min_samples_factor=0)
    xs = torch.tensor([[0.0], [1.0], [2.0], [10.0]], dtype=F64)
    ys = torch.tensor([[0.0], [3.0], [1.0], [7.0]], dtype=F64)
    m.inputs[0, :4], m.outputs[0, :4], m.count[:] = xs, ys, 4
    m.insert(torch.tensor([[1.1]], dtype=F64), torch.tensor([[9.0]], dtype=F64))
    ref = RefLLR(12, 1, 1, 3, smoothing="sequential")
    ref.n = 1
    ref.knn = lambda q: sorted(range(ref.count), key=lambda i: abs(ref.X[i, 0] - q[0]))[:3]
    ref.X[:4], ref.Y[:4], ref.count = xs.numpy(), ys.numpy(), 4
    ref.insert(np.array([1.1]), np.array([9.0]))
    np.testing.assert_allclose(m.outputs[0, :5].numpy(), ref.Y[:5], atol=1e-12)
    assert m.outputs[0, 3].item() == 7.0  # row 3 is not a neighbour


@pytest.mark.parametrize("search", ["exact", "reference_tree"])
@pytest.mark.parametrize("weighting", ["uniform", "gaussian"])
def test_triangular_sequential_smoothing_equals_the_loop(weighting, search):
    """``smoothing_solver="triangular"`` writes what the k refits in turn write (to rounding),
    from empty memories (partly filled neighbourhoods) to full ones (evictions), with masks."""
    mems = [
        LLR(
            3,
            30,
            2,
            2,
            6,
            weighting=weighting,
            smoothing="sequential",
            smoothing_solver=solver,
            search=search,
            min_samples_factor=1,
        )
        for solver in ("loop", "triangular")
    ]
    simultaneous = LLR(3, 30, 2, 2, 6, weighting=weighting, search=search, min_samples_factor=1)
    mems.append(simultaneous)
    g = torch.Generator().manual_seed(5)
    for _ in range(120):
        x = torch.randn(3, 2, dtype=F64, generator=g)
        y = torch.randn(3, 2, dtype=F64, generator=g) * 10
        mask = torch.rand(3, generator=g) > 0.2
        slots = [m.insert(x, y, mask) for m in mems]
        assert torch.equal(slots[0], slots[1])
        torch.testing.assert_close(mems[1].outputs, mems[0].outputs, rtol=0, atol=1e-11)
    assert (mems[0].count == 30).all()  # the memories filled up and evicted
    # The in-place order matters here (the check could fail): simultaneous smoothing differs.
    assert (mems[0].outputs - simultaneous.outputs).abs().max() > 1e-3


def test_smoothing_solver_is_checked():
    with pytest.raises(ValueError, match="^smoothing_solver must be one of"):
        LLR(1, 10, 1, 1, 3, smoothing="sequential", smoothing_solver="qr")
    with pytest.raises(ValueError, match="^smoothing_solver must be one of"):
        LearnerParams(smoothing_solver="qr")
    lp = LearnerParams(smoothing="sequential", smoothing_solver="triangular")
    actor = Actor(2, 1.5, lp)
    assert actor.llr.smoothing_solver == "triangular"
    # Simultaneous smoothing has no in-place order: the solver does not change it, bit for bit.
    g = torch.Generator().manual_seed(2)
    mems = [LLR(2, 12, 2, 1, 4, smoothing_solver=s) for s in ("loop", "triangular")]
    for _ in range(30):
        x, y = torch.randn(2, 2, dtype=F64, generator=g), torch.randn(2, 1, dtype=F64, generator=g)
        for m in mems:
            m.insert(x, y)
    assert torch.equal(mems[0].outputs, mems[1].outputs)


def test_l6_evenly_rejects_crowded_and_evicts_sparse():
    m = LLR(1, 12, 1, 1, 3, min_samples_factor=0)
    xs = torch.tensor(
        [[0.0], [0.1], [0.2], [5.0], [10.0], [0.15], [3.0], [7.0], [8.0], [9.0], [1.0], [2.0]],
        dtype=F64,
    )
    for x in xs:
        m.insert(x[None], torch.zeros(1, 1, dtype=F64))
    assert m.count.item() == 12
    ref = RefLLR(12, 1, 1, 3)
    ref.knn = lambda q: sorted(range(ref.count), key=lambda i: abs(ref.X[i, 0] - q[0]))[:3]
    ref.X, ref.Y, ref.rel, ref.count = (
        m.inputs[0].numpy().copy(),
        m.outputs[0].numpy().copy(),
        m.relevance[0].numpy().copy(),
        12,
    )
    # Crowded region: rejected, but smoothing and relevance updates still happened.
    m.outputs[0, 1] = 4.0
    ref.Y[1] = 4.0
    before, inputs_before = m.outputs.clone(), m.inputs.clone()  # after the hand-set value
    pos = m.insert(torch.tensor([[0.15]], dtype=F64), torch.tensor([[1.0]], dtype=F64))
    assert pos.item() == -1 == ref.insert(np.array([0.15]), np.array([1.0]))
    assert not torch.equal(m.outputs, before)  # the neighbours were smoothed
    assert torch.equal(m.inputs, inputs_before)  # rejected: no row was replaced
    np.testing.assert_allclose(m.outputs[0].numpy(), ref.Y, atol=1e-12)
    np.testing.assert_allclose(m.relevance[0].numpy(), ref.rel, atol=1e-15)
    # Sparse region: evicts the lowest-index row of minimum relevance.
    min_rel = m.relevance[0].min()
    lowest = int((m.relevance[0] == min_rel).nonzero()[0])
    pos = m.insert(torch.tensor([[20.0]], dtype=F64), torch.tensor([[1.0]], dtype=F64))
    assert pos.item() == lowest == ref.insert(np.array([20.0]), np.array([1.0]))
    assert m.inputs[0, lowest, 0].item() == 20.0


def test_evenly_long_stream_matches_reference():
    """≥ 5000 random inserts into a memory of 50: the same replacement/rejection sequence."""
    rng = np.random.default_rng(4)
    N, n, l, k = 50, 2, 1, 5
    m = LLR(1, N, n, l, k)
    ref = RefLLR(N, n, l, k)
    rejected = 0
    for step in range(5000):
        x = rng.uniform(-1, 1, size=n) * (1 + (step % 7 == 0) * 3)
        y = rng.normal(size=l)
        pos = m.insert(t(x)[None], t(y)[None]).item()
        assert pos == ref.insert(x, y), step
        rejected += pos == -1
    assert 0 < rejected < 5000
    np.testing.assert_array_equal(m.inputs[0].numpy(), ref.X)
    np.testing.assert_allclose(m.outputs[0].numpy(), ref.Y, atol=1e-8)


def test_insert_mask_leaves_learners_untouched():
    torch.manual_seed(1)
    m = LLR(3, 20, 2, 1, 4)
    for _ in range(15):
        m.insert(torch.randn(3, 2, dtype=F64), torch.randn(3, 1, dtype=F64))
    snap = {k: v.clone() for k, v in m.state_dict().items()}
    mask = torch.tensor([True, False, True])
    pos = m.insert(torch.randn(3, 2, dtype=F64), torch.randn(3, 1, dtype=F64), mask)
    assert pos[1].item() == -1
    for key, v in m.state_dict().items():
        assert torch.equal(v[1], snap[key][1]), key
    assert m.count.tolist() == [16, 15, 16]


def test_add_to_set_semantics_and_clamp():
    m = LLR(2, 10, 1, 1, 2)
    m.outputs[:, :, 0] = torch.arange(10, dtype=F64)
    idx = torch.tensor([[1, 3, 3, -1], [9, 9, 0, 2]])
    m.add_to(idx, torch.tensor([[0.5], [2.0]], dtype=F64), -1.0, 9.5)
    out = m.outputs[..., 0]
    assert out[0].tolist() == [0, 1.5, 2, 3.5, 4, 5, 6, 7, 8, 9]
    assert out[1].tolist() == [2, 1, 4, 3, 4, 5, 6, 7, 8, 9.5]
    # No valid entry in a learner: untouched.
    before = m.outputs.clone()
    m.add_to(torch.tensor([[-1, -1], [-1, -1]]), torch.ones(2, 1, dtype=F64), -5, 5)
    assert torch.equal(m.outputs, before)


def test_add_all_clamps_every_row():
    m = LLR(1, 4, 1, 1, 2)
    m.outputs[0, :, 0] = torch.tensor([-10.0, -1.0, 0.0, 0.0], dtype=F64)
    m.add_all(torch.tensor([[0.0, -5.0, 1.0, -0.5]], dtype=F64), -3.0, 0.0)
    assert m.outputs[0, :, 0].tolist() == [-3.0, -3.0, 0.0, -0.5]


# ---------------------------------------------------------------------------------------------
# L8: batch invariance.
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("weighting", ["uniform", "gaussian"])
def test_l8_batch_invariance_bitwise(weighting):
    B, N, n, l, k = 8, 40, 3, 2, 10
    rng = np.random.default_rng(5)
    big = LLR(B, N, n, l, k, weighting=weighting)
    alone = LLR(1, N, n, l, k, weighting=weighting)
    target = 5
    for _step in range(60):
        x = rng.normal(size=(B, n))
        y = rng.normal(size=(B, l))
        # learners fill at different rates; learner 5 stays below k for a while
        mask = torch.tensor(rng.uniform(size=B) < 0.7)
        p_big = big.insert(t(x), t(y), mask)
        if bool(mask[target]):
            p_one = alone.insert(t(x[target : target + 1]), t(y[target : target + 1]))
            assert p_big[target].item() == p_one.item()
        q = t(rng.normal(size=(B, 4, n)))
        r_big = big.query(q, diagnostics=True)
        r_one = alone.query(q[target : target + 1], diagnostics=True)
        assert torch.equal(r_big.value[target], r_one.value[0])
        assert torch.equal(r_big.slopes[target], r_one.slopes[0])
        assert torch.equal(r_big.variance[target], r_one.variance[0])
    for key, v in alone.state_dict().items():
        assert torch.equal(big.state_dict()[key][target], v[0]), key


@pytest.mark.parametrize("weighting", ["uniform", "gaussian"])
@pytest.mark.parametrize("smoothing", ["simultaneous", "sequential"])
def test_insert_fast_paths_equal_the_masked_path(weighting, smoothing):
    """The shortcuts of insert — no masks once every memory is full and every learner takes
    part, a compact copy of the memories when a mask leaves only some — write the same bits
    as the general masked path (a query passed as ``neighbours`` always takes that path)."""
    B, N, n, l, k = 6, 30, 2, 1, 6
    rng = np.random.default_rng(11)
    fast = LLR(B, N, n, l, k, weighting=weighting, smoothing=smoothing)
    slow = LLR(B, N, n, l, k, weighting=weighting, smoothing=smoothing)
    for step in range(120):  # fills the memories (N = 30) after a few dozen steps
        x, y = t(rng.normal(size=(B, n))), t(rng.normal(size=(B, l)))
        mask = None if step % 3 else torch.tensor(rng.uniform(size=B) < 0.5)
        general = torch.ones(B, dtype=torch.bool) if mask is None else mask
        p_fast = fast.insert(x, y, mask)
        p_slow = slow.insert(x, y, general, neighbours=slow.query(x))
        assert torch.equal(p_fast, p_slow)
        for key, v in slow.state_dict().items():
            assert torch.equal(fast.state_dict()[key], v), (step, key)
    assert bool((fast.count == N).all())
    assert fast.query(x).dense and not LLR(B, N, n, l, k).query(x).dense


def test_repeated_query_is_reused_only_while_the_memory_is_unchanged():
    rng = np.random.default_rng(2)
    m = filled(LLR(2, 30, 2, 1, 5), rng, 20)
    x = t(rng.normal(size=(2, 2)))
    first = m.query(x)
    assert m.query(x.clone()) is first  # same points, unchanged memory: the kept answer
    assert m.query(x, diagnostics=True) is not first  # it had no diagnostics
    assert m.query(x + 1e-12) is not first  # other points
    before = m.query(x)
    with torch.no_grad():
        m.outputs[0, 0] += 1.0  # a write by hand bumps the buffer's version
    after = m.query(x)
    assert after is not before
    assert not torch.equal(after.value, before.value) or 0 not in before.indices[0].tolist()
    fresh = LLR(2, 30, 2, 1, 5)
    fresh.load_state_dict(m.state_dict())
    assert torch.equal(fresh.query(x).value, m.query(x).value)
    m.insert(x, t(rng.normal(size=(2, 1))))
    assert m.query(x) is not after
    xg = x.clone().requires_grad_(True)
    assert m.query(xg) is not m.query(xg)  # with autograd through x: always computed


def test_slot_rows_and_add_rows_equal_the_masked_set_update():
    """K ∪ {pos} without masks (a rejected pos lists K's first row again) writes what the masked
    set update writes, duplicates included."""
    B, N = 4, 12
    rng = np.random.default_rng(4)
    a, b = LLR(B, N, 2, 1, 3), LLR(B, N, 2, 1, 3)
    for _ in range(N):  # full memories: dense answers
        x, y = t(rng.normal(size=(B, 2))), t(rng.normal(size=(B, 1)))
        a.insert(x, y)
        b.insert(x, y)
    q = a.query(t(rng.normal(size=(B, 2))))
    assert q.dense
    pos = torch.tensor([-1, 5, int(q.indices[2, 1]), -1])  # rejected, new row, a row of K
    rows, valid = q.with_slot(pos, None)
    assert valid is None and torch.equal(rows[[0, 3], -1], q.indices[[0, 3], 0])
    delta = t(rng.normal(size=(B, 1)))
    a.add_rows(rows, delta, -0.5, 0.5)
    rows_m, valid_m = q.with_slot(pos, torch.ones(B, dtype=torch.bool))
    assert torch.equal(valid_m[:, -1], pos >= 0)
    b.add_to(rows_m, delta, -0.5, 0.5, valid_m)
    assert torch.equal(a.outputs, b.outputs)


# ---------------------------------------------------------------------------------------------
# Degenerate inputs stay finite.
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("weighting", ["uniform", "gaussian"])
def test_degenerate_neighbourhoods_are_finite(weighting):
    m = LLR(3, 30, 2, 1, 10, weighting=weighting)
    for i in range(25):
        same = torch.zeros(1, 2, dtype=F64)  # all identical
        line = torch.tensor([[i * 0.1, 2 * i * 0.1]], dtype=F64)  # collinear
        huge = torch.tensor([[1e6 * (i % 3), -1e6]], dtype=F64)  # extreme but finite
        x = torch.cat([same, line, huge])
        m.insert(x, torch.randn(3, 1, dtype=F64) * 100)
        r = m.query(torch.randn(3, 5, 2, dtype=F64), diagnostics=True)
        assert bool(torch.isfinite(r.value).all()) and bool(torch.isfinite(r.slopes).all())
        assert not bool(torch.isnan(r.variance).any())
        assert bool(torch.isfinite(m.outputs).all())


# ---------------------------------------------------------------------------------------------
# Property-based tests.
# ---------------------------------------------------------------------------------------------
@settings(max_examples=30, deadline=None)
@given(
    B=st.integers(1, 4),
    N=st.integers(2, 30),
    n=st.integers(1, 3),
    l=st.integers(1, 2),
    kfrac=st.floats(0, 1),
    inserts=st.integers(0, 40),
    M=st.integers(1, 3),
    weighting=st.sampled_from(["uniform", "gaussian"]),
    smoothing=st.sampled_from(["simultaneous", "sequential"]),
    seed=st.integers(0, 2**16),
)
def test_property_shapes_finite_and_affine_consistency(
    B, N, n, l, kfrac, inserts, M, weighting, smoothing, seed
):
    g = torch.Generator().manual_seed(seed)
    k = 2 + int(kfrac * (N - 2))
    m = LLR(B, N, n, l, k, weighting=weighting, smoothing=smoothing)
    for _ in range(inserts):
        x = torch.randn(B, n, generator=g, dtype=F64)
        pos = m.insert(x, torch.randn(B, l, generator=g, dtype=F64))
        assert pos.shape == (B,) and bool(((pos >= -1) & (pos < N)).all())
    assert bool((m.count <= N).all()) and m.count.tolist() == [min(inserts, N)] * B
    q = torch.randn(B, M, n, generator=g, dtype=F64)
    r = m.query(q, diagnostics=True)
    assert r.value.shape == (B, M, l) and r.slopes.shape == (B, M, l, n)
    assert r.indices.shape == (B, M, k) and r.variance.shape == (B, M, l)
    assert bool(torch.isfinite(r.value).all())
    recon = (r.slopes @ q.unsqueeze(-1)).squeeze(-1) + r.bias
    assert torch.allclose(recon, r.value, atol=1e-9)
    assert bool(torch.isfinite(m.outputs).all()) and bool((m.relevance >= 0).all())


# ---------------------------------------------------------------------------------------------
# Bad input.
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, exc, field",
    [
        (dict(k=1), ValueError, "k"),
        (dict(k=51), ValueError, "k"),
        (dict(capacity=0), ValueError, "capacity"),
        (dict(ridge=-1.0), ValueError, "ridge"),
        (dict(weighting="triangle"), ValueError, "weighting"),
        (dict(smoothing="lazy"), ValueError, "smoothing"),
        (dict(batch_size=0), ValueError, "batch_size"),
        (dict(in_dim=0), ValueError, "in_dim"),
        (dict(dtype=torch.int64), TypeError, "dtype"),
    ],
)
def test_bad_constructor_arguments(kwargs, exc, field):
    args = dict(batch_size=2, capacity=50, in_dim=2, out_dim=1, k=5)
    args.update(kwargs)
    with pytest.raises(exc, match=field):
        LLR(**args)


def test_bad_query_and_insert_inputs():
    m = LLR(2, 20, 2, 1, 5)
    with pytest.raises(ValueError, match=r"^x must have shape \[2, 2\], got \[3, 2\]"):
        m.query(torch.zeros(3, 2, dtype=F64))
    with pytest.raises(ValueError, match=r"^x must have shape \[2, 2\]"):
        m.query(torch.zeros(2, 3, dtype=F64))
    with pytest.raises(TypeError, match="^x must have dtype torch.float64"):
        m.query(torch.zeros(2, 2, dtype=torch.float32))
    with pytest.raises(ValueError, match="finite"):
        m.query(torch.tensor([[0.0, float("nan")], [0.0, 0.0]], dtype=F64))
    with pytest.raises(ValueError, match="^y must be finite"):
        m.insert(torch.zeros(2, 2, dtype=F64), torch.tensor([[1.0], [float("inf")]], dtype=F64))
    with pytest.raises(ValueError, match=r"^y must have shape \[2, 1\]"):
        m.insert(torch.zeros(2, 2, dtype=F64), torch.zeros(2, 2, dtype=F64))
    with pytest.raises(TypeError, match="mask"):
        m.insert(torch.zeros(2, 2, dtype=F64), torch.zeros(2, 1, dtype=F64), torch.ones(2))
    assert m.count.tolist() == [0, 0]  # nothing was written by the rejected calls


@settings(max_examples=40, deadline=None)
@given(
    N=st.integers(2, 25),
    n=st.integers(1, 3),
    kfrac=st.floats(0, 1),
    kind=st.sampled_from(["duplicates", "collinear", "extreme", "tiny"]),
    weighting=st.sampled_from(["uniform", "gaussian"]),
    smoothing=st.sampled_from(["simultaneous", "sequential"]),
    seed=st.integers(0, 2**16),
    exponent=st.integers(-12, 100),
)
def test_fuzz_degenerate_samples_never_nan(N, n, kfrac, kind, weighting, smoothing, seed, exponent):
    """The fuzz of benchmarks/fuzz_llr.py at a small budget: finite inputs, finite outputs."""
    g = torch.Generator().manual_seed(seed)
    k = 2 + int(kfrac * (N - 2))
    B = 3
    m = LLR(B, N, n, 1, k, weighting=weighting, smoothing=smoothing)
    base = torch.randn(B, n, generator=g, dtype=F64)
    for _i in range(2 * N + 5):
        if kind == "duplicates":
            x = base.clone()
        elif kind == "collinear":
            x = torch.randn(B, 1, generator=g, dtype=F64) * torch.linspace(1, 2, n, dtype=F64)
        elif kind == "extreme":
            x = torch.randn(B, n, generator=g, dtype=F64) * 10.0**exponent
        else:
            x = base + 1e-12 * torch.randn(B, n, generator=g, dtype=F64)
        pos = m.insert(x, torch.randn(B, 1, generator=g, dtype=F64) * 100)
        r = m.query(x, diagnostics=True)
        m.add_to(torch.cat([r.indices, pos[:, None]], 1), torch.ones(B, 1, dtype=F64), -1e3, 1e3)
        assert bool(torch.isfinite(r.value).all()) and bool(torch.isfinite(r.slopes).all())
        assert not bool(torch.isnan(r.variance).any() or torch.isnan(r.mean_distance).any())
        assert bool(torch.isfinite(m.outputs).all()) and bool(torch.isfinite(m.relevance).all())


def test_add_to_and_add_all_bad_input():
    m = LLR(2, 10, 1, 1, 2)
    with pytest.raises(TypeError, match="indices"):
        m.add_to(torch.zeros(2, 3), torch.zeros(2, 1, dtype=F64), -1, 1)
    with pytest.raises(ValueError, match="indices"):
        m.add_to(torch.full((2, 3), 10), torch.zeros(2, 1, dtype=F64), -1, 1)
    with pytest.raises(ValueError, match="delta"):
        m.add_to(
            torch.zeros(2, 3, dtype=torch.int64), torch.full((2, 1), float("nan"), dtype=F64), -1, 1
        )
    with pytest.raises(ValueError, match="^low and high must be finite with low <= high"):
        m.add_to(torch.zeros(2, 3, dtype=torch.int64), torch.zeros(2, 1, dtype=F64), 1, -1)
    with pytest.raises(ValueError, match="delta"):
        m.add_all(torch.zeros(2, 9, dtype=F64), -1, 1)
