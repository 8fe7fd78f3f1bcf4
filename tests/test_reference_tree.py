"""The reference's stale kd-tree neighbour selection (``LLR(search="reference_tree")``) against
an independent plain-loop re-implementation of the rule (spec §15, issue 21)."""

import numpy as np
import pytest
import torch

from dynamlac_torch import LLR

F64 = torch.float64


class StaleTreeRef:
    """One uniform-weight LLR memory whose neighbour search reads a snapshot of the inputs taken
    after every ``every``-th stored sample; everything else reads the current rows."""

    def __init__(self, N, n, l, k, every, ridge=1e-6):
        self.X, self.Y, self.rel = np.zeros((N, n)), np.zeros((N, l)), np.zeros(N)
        self.TX, self.tcount, self.pending = np.zeros((N, n)), 0, 0
        self.count, self.N, self.n, self.k, self.every, self.ridge = 0, N, n, k, every, ridge

    def knn(self, q):
        if self.count <= 4 * self.n or self.tcount == 0:
            return []
        d_snap = [np.linalg.norm(self.TX[i] - q) for i in range(self.tcount)]
        return sorted(range(self.tcount), key=lambda i: d_snap[i])[: min(self.k, self.tcount)]

    def fit(self, rows):
        A = np.array([np.append(self.X[i], 1.0) for i in rows])
        Bm = np.array([self.Y[i] for i in rows])
        return np.linalg.solve(A.T @ A + self.ridge * np.eye(self.n + 1), A.T @ Bm)

    def query(self, q):
        rows = self.knn(q)
        if not rows:
            return np.zeros(self.Y.shape[1]), rows, []
        dist = [np.linalg.norm(self.X[i] - q) for i in rows]  # current rows
        return np.append(q, 1.0) @ self.fit(rows), rows, dist

    def insert(self, x, y):
        K = self.knn(x)
        if K:
            beta = self.fit(K)
            for j in K:
                self.Y[j] = np.append(self.X[j], 1.0) @ beta
            for j in K:
                self.rel[j] = np.mean([np.linalg.norm(self.X[j] - self.X[m]) for m in K])
            rel = np.mean([np.linalg.norm(x - self.X[m]) for m in K])
        else:
            rel = 0.0
        if self.count < self.N:
            pos, self.count = self.count, self.count + 1
        else:
            pos = int(np.argmin(self.rel))
            if rel <= self.rel[pos]:
                return -1
        self.X[pos], self.Y[pos], self.rel[pos] = x, y, rel
        self.pending += 1
        if self.pending >= self.every:
            self.TX, self.tcount, self.pending = self.X.copy(), self.count, 0
        return pos


def t(a):
    return torch.as_tensor(np.asarray(a), dtype=F64)


@pytest.mark.parametrize("every", [1, 3, 5])
def test_stale_tree_matches_plain_loop_reference(every):
    """Insert streams with evictions and rejections; queries between them: same slots, same
    neighbour rows, distances to the current rows, outputs and relevances."""
    rng = np.random.default_rng(every)
    B, N, n, l, k = 2, 24, 2, 1, 4
    m = LLR(B, N, n, l, k, search="reference_tree", tree_rebuild_every=every)
    refs = [StaleTreeRef(N, n, l, k, every) for _ in range(B)]
    stale_sets = 0
    for step in range(300):
        x = rng.uniform(-1, 1, size=(B, n)) * (1 + 3 * (step % 5 == 0))
        y = rng.normal(size=(B, l))
        pos = m.insert(t(x), t(y))
        for b in range(B):
            assert pos[b].item() == refs[b].insert(x[b], y[b]), (step, b)
        q = rng.uniform(-1.5, 1.5, size=(B, n))
        ans = m.query(t(q))
        exact = LLR(B, N, n, l, k)
        exact.load_state_dict(
            {key: v for key, v in m.state_dict().items() if not key.startswith("tree_")}
        )
        ex = exact.query(t(q))
        for b in range(B):
            value, rows, dist = refs[b].query(q[b])
            got = ans.indices[b][ans.valid[b]].tolist()
            assert got == rows, (step, b)
            np.testing.assert_allclose(ans.distances[b][ans.valid[b]].numpy(), dist, rtol=1e-13)
            np.testing.assert_allclose(ans.value[b].numpy(), value, atol=1e-9)
            stale_sets += set(got) != set(ex.indices[b][ex.valid[b]].tolist())
    for b in range(B):
        np.testing.assert_array_equal(m.inputs[b].numpy(), refs[b].X)
        np.testing.assert_allclose(m.outputs[b].numpy(), refs[b].Y, atol=1e-8)
        np.testing.assert_allclose(m.relevance[b].numpy(), refs[b].rel, rtol=1e-12, atol=1e-15)
        assert m.tree_count[b].item() == refs[b].tcount
    # The snapshot really is stale for every > 1 (and never for every = 1).
    assert (stale_sets > 0) == (every > 1)


def test_rebuild_every_one_is_exact_search_bit_for_bit():
    rng = np.random.default_rng(0)
    B, N, n, l, k = 3, 40, 2, 1, 6
    a = LLR(B, N, n, l, k)
    b = LLR(B, N, n, l, k, search="reference_tree", tree_rebuild_every=1)
    for step in range(200):
        x = t(rng.uniform(-1, 1, size=(B, n)))
        y = t(rng.normal(size=(B, l)))
        mask = torch.tensor(rng.random(B) < 0.8) if step % 3 == 0 else None
        assert torch.equal(a.insert(x, y, mask), b.insert(x, y, mask))
        q = t(rng.uniform(-1, 1, size=(B, 5, n)))
        qa, qb = a.query(q, diagnostics=True), b.query(q, diagnostics=True)
        for f in ("value", "indices", "distances", "variance", "mean_distance"):
            assert torch.equal(getattr(qa, f), getattr(qb, f)), (step, f)
    for name in ("inputs", "outputs", "relevance", "count"):
        assert torch.equal(getattr(a, name), getattr(b, name))
    assert torch.equal(b.tree_inputs, b.inputs)


def test_stale_tree_state_is_checkpointed_and_reset():
    rng = np.random.default_rng(1)
    m = LLR(2, 20, 2, 1, 4, search="reference_tree", tree_rebuild_every=5)
    for _ in range(13):
        m.insert(t(rng.normal(size=(2, 2))), t(rng.normal(size=(2, 1))))
    sd = m.state_dict()
    assert {"tree_inputs", "tree_count", "tree_pending"} <= set(sd)
    assert m.tree_count.tolist() == [10, 10] and m.tree_pending.tolist() == [3, 3]
    other = LLR(2, 20, 2, 1, 4, search="reference_tree", tree_rebuild_every=5)
    other.load_state_dict(sd)
    q = t(rng.normal(size=(2, 2)))
    assert torch.equal(other.query(q).value, m.query(q).value)
    m.reset(torch.tensor([True, False]))
    assert m.tree_count.tolist() == [0, 10] and m.tree_pending.tolist() == [0, 3]
    assert "tree_inputs" not in LLR(2, 20, 2, 1, 4).state_dict()  # default state unchanged


def test_bad_search_arguments_name_the_field():
    with pytest.raises(ValueError, match="search"):
        LLR(1, 10, 2, 1, 3, search="kdtree")
    with pytest.raises(ValueError, match="tree_rebuild_every"):
        LLR(1, 10, 2, 1, 3, search="reference_tree", tree_rebuild_every=0)
