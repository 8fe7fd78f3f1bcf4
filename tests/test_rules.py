"""Update rules against explicit computations on tiny memories (spec §6, §7)."""

import copy

import pytest
import torch

from dynamlac_torch.approximators import Actor, Critic, ProcessModel
from dynamlac_torch.params import LearnerParams
from dynamlac_torch.rules import (
    critic_td_update,
    critic_values,
    mlac_actor_update,
    mlac_gradient,
    sac_actor_update,
)

F64 = torch.float64
SMALL = LearnerParams(
    actor_memory=30, actor_k=4, critic_memory=30, critic_k=5, model_memory=40, model_k=6
)


def filled_critic(B=2, n_samples=20, seed=0):
    g = torch.Generator().manual_seed(seed)
    c = Critic(B, SMALL)
    for _ in range(n_samples):
        s = torch.randn(B, 2, generator=g, dtype=F64)
        c.llr.insert(s, -100 * torch.rand(B, 1, generator=g, dtype=F64))
    c.traces.copy_(torch.rand(B, SMALL.critic_memory, generator=g, dtype=F64))
    return c


def test_traced_critic_update_matches_plain_loop():
    B = 2
    critic = filled_critic(B)
    ref = copy.deepcopy(critic)
    s = torch.randn(B, 2, dtype=F64)
    s2 = torch.randn(B, 2, dtype=F64)
    r = torch.tensor([[-3.0], [-50.0]], dtype=F64)
    alpha, gamma, lam = 0.2, 0.97, 0.65
    q_s, v_next = critic_values(critic, s, s2)
    delta = critic_td_update(critic, s, r, v_next, alpha=alpha, gamma=gamma, lambda_=lam, query=q_s)
    # Reference: the same steps written as plain loops over learners and slots.
    for b in range(B):
        qb = ref.llr.query(s)
        v = qb.value[b, 0].item()
        vn = ref.llr.query(s2).value[b, 0].item()
        d = r[b, 0].item() + gamma * vn - v
        assert abs(d - delta[b, 0].item()) < 1e-12
        K = qb.indices[b][qb.valid[b]].tolist()
        target = torch.full((B, 1), v + d, dtype=F64)
        maskb = torch.zeros(B, dtype=torch.bool)
        maskb[b] = True
        pos = ref.llr.insert(s, target, maskb)[b].item()
        e = ref.traces[b].tolist()
        u = [0.0] * len(e)
        for i in range(len(e)):
            e[i] *= lam * gamma
            u[i] = alpha * e[i] * d
        for j in K:
            e[j], u[j] = 1.0, alpha * d
        if pos != -1:
            e[pos], u[pos] = 1.0, 0.0
        y = ref.llr.outputs[b, :, 0].tolist()
        y = [min(max(y[i] + u[i], -3000.0), 0.0) for i in range(len(y))]
        assert torch.allclose(critic.llr.outputs[b, :, 0], torch.tensor(y, dtype=F64), atol=1e-12)
        assert torch.allclose(critic.traces[b], torch.tensor(e, dtype=F64), atol=1e-15)


def test_simulated_critic_update_set_update_without_traces():
    B = 2
    critic = filled_critic(B, n_samples=30)  # full memory: insertion may reject or evict
    traces = critic.traces.clone()
    before = critic.llr.outputs.clone()
    ref = copy.deepcopy(critic)
    s = torch.randn(B, 2, dtype=F64)
    v_next = torch.tensor([[-10.0], [-20.0]], dtype=F64)
    r = torch.tensor([[-1.0], [-2.0]], dtype=F64)
    q = critic.query(s)
    delta = critic_td_update(critic, s, r, v_next, alpha=0.3, gamma=0.9, query=q)
    assert torch.equal(critic.traces, traces)
    v = q.value
    assert torch.allclose(delta, r + 0.9 * v_next - v, atol=1e-12)
    pos = ref.llr.insert(s, v + delta, neighbours=q)
    for b in range(B):
        rows = set(q.indices[b][q.valid[b]].tolist()) | ({pos[b].item()} - {-1})
        want = ref.llr.outputs[b, :, 0].clone()
        for j in rows:
            want[j] = min(max(want[j].item() + 0.3 * delta[b, 0].item(), -3000.0), 0.0)
        assert torch.allclose(critic.llr.outputs[b, :, 0], want, atol=1e-12)
        if pos[b] >= 0:  # the new sample holds V + δ + α·δ (clamped)
            expect = min(max(v[b, 0].item() + 1.3 * delta[b, 0].item(), -3000), 0)
            assert abs(critic.llr.outputs[b, pos[b], 0].item() - expect) < 1e-12
    assert not torch.equal(before, critic.llr.outputs)


def test_masked_critic_update_leaves_learner_untouched():
    critic = filled_critic(3)
    snap = copy.deepcopy(critic.state_dict())
    s = torch.randn(3, 2, dtype=F64)
    mask = torch.tensor([True, False, True])
    for lam in (None, 0.65):
        q, vn = critic_values(critic, s, s)
        critic_td_update(
            critic,
            s,
            -torch.ones(3, 1, dtype=F64),
            vn,
            alpha=0.2,
            gamma=0.97,
            lambda_=lam,
            query=q,
            mask=mask,
        )
    for key, v in critic.state_dict().items():
        assert torch.equal(v[1], snap[key][1]), key


def test_sac_actor_update_delta_and_shift():
    B = 2
    u_max = 1.5
    actor = Actor(B, u_max, SMALL)
    g = torch.Generator().manual_seed(3)
    for _ in range(15):
        actor.llr.insert(
            torch.randn(B, 2, generator=g, dtype=F64),
            torch.rand(B, 1, generator=g, dtype=F64) - 0.5,
        )
    ref = copy.deepcopy(actor)
    s = torch.randn(B, 2, dtype=F64)
    a = torch.tensor([[0.4], [1.5]], dtype=F64)
    eps = torch.tensor([[0.3], [2.0]], dtype=F64)  # unclipped noise
    delta = torch.tensor([[-5.0], [0.2]], dtype=F64)
    _, q = actor.query(s)
    step = sac_actor_update(actor, s, a, eps, delta, 0.03, query=q)
    assert torch.allclose(step, 0.03 * delta * eps)
    pos = ref.llr.insert(s, a.clamp(-u_max, u_max), neighbours=q)
    for b in range(B):
        rows = set(q.indices[b][q.valid[b]].tolist()) | ({pos[b].item()} - {-1})
        want = ref.llr.outputs[b, :, 0].clone()
        for j in rows:
            want[j] = min(max(want[j].item() + step[b, 0].item(), -u_max), u_max)
        assert torch.allclose(actor.llr.outputs[b, :, 0], want, atol=1e-12)
    # The new sample holds clamp(a + Δ): 0.4 − 0.045 and clamp(1.5 + 0.012) = 1.5.
    assert abs(actor.llr.outputs[0, pos[0], 0].item() - (0.4 - 0.045)) < 1e-12
    assert actor.llr.outputs[1, pos[1], 0].item() == 1.5


def test_actor_insert_paper_option():
    actor = Actor(1, 3.0, LearnerParams(actor_memory=30, actor_k=4, actor_insert="paper"))
    for i in range(12):
        actor.llr.insert(torch.tensor([[0.1 * i, 0.0]], dtype=F64), torch.zeros(1, 1, dtype=F64))
    s = torch.tensor([[0.55, 0.0]], dtype=F64)
    pi, q = actor.query(s)
    actor.insert_and_shift(
        s, torch.tensor([[2.0]], dtype=F64), torch.tensor([[0.5]], dtype=F64), query=q
    )
    # Stores π(s) + Δ (here π = 0), not the executed action 2.0; the new row is not shifted again.
    assert abs(actor.llr.outputs[0, 12, 0].item() - 0.5) < 1e-12


def filled_model_and_critic(B=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    model = ProcessModel(B, SMALL)
    critic = filled_critic(B, seed=seed)
    for _ in range(30):
        s = torch.randn(B, 2, generator=g, dtype=F64)
        u = torch.rand(B, 1, generator=g, dtype=F64) * 2 - 1
        model.write(s, u, s + 0.1 * torch.cat([s[:, 1:], u], -1))
    return model, critic


def test_mlac_gradient_is_product_of_local_slopes():
    model, critic = filled_model_and_critic()
    s = torch.randn(2, 2, dtype=F64) * 0.5
    u = torch.tensor([[0.2], [-0.7]], dtype=F64)
    grad = mlac_gradient(model, critic, s, u)
    pred = model.query(s, u)
    jv = critic.query(pred.next_state).slopes  # [B, 1, 2]   ∂V/∂s at ŝ'
    jf = pred.slopes[:, :, 2:3]  # [B, 2, 1]   ∂ŝ'/∂u
    expect = (jv @ jf)[:, 0, :]
    assert torch.allclose(grad.g, expect, atol=1e-10)
    assert bool((expect != 0).all())


def test_mlac_gradient_zero_while_memories_are_small():
    model = ProcessModel(1, SMALL)
    critic = filled_critic(1)
    s = torch.zeros(1, 2, dtype=F64)
    for _i in range(6):  # 6 inserts (< 13 samples): the model cannot answer
        model.llr.insert(torch.randn(1, 3, dtype=F64), torch.randn(1, 2, dtype=F64))
    g = mlac_gradient(model, critic, s, torch.zeros(1, 1, dtype=F64)).g
    assert torch.equal(g, torch.zeros(1, 1, dtype=F64))


def test_mlac_actor_update_costa_and_grondman():
    model, critic = filled_model_and_critic()
    actor = Actor(2, 3.0, SMALL)
    for _ in range(12):
        actor.llr.insert(torch.randn(2, 2, dtype=F64), torch.rand(2, 1, dtype=F64))
    s = torch.randn(2, 2, dtype=F64) * 0.5
    a = torch.tensor([[0.5], [-1.0]], dtype=F64)
    g = mlac_gradient(model, critic, s, a).g
    step = mlac_actor_update(copy.deepcopy(actor), model, critic, s, a, 0.03)
    assert torch.allclose(step, 0.03 * g, atol=1e-12)
    pi, _ = actor.query(s)
    g_pi = mlac_gradient(model, critic, s, pi).g
    want = 0.97 * g_pi - 2 * pi
    want = torch.where(pi.abs() > 0.92 * 3.0, torch.zeros_like(want), want)
    step = mlac_actor_update(actor, model, critic, s, a, 0.03, variant="grondman")
    assert torch.allclose(step, 0.03 * want, atol=1e-12)
    with pytest.raises(ValueError, match="variant"):
        mlac_actor_update(actor, model, critic, s, a, 0.03, variant="other")


def test_model_seam_duplication_forward_crossing():
    model = ProcessModel(1, SMALL)
    s = torch.tensor([[9.8, 1.0]], dtype=F64)
    s2 = torch.tensor([[-9.9, 1.2]], dtype=F64)  # wrapped forward through +10 → −10
    u = torch.tensor([[0.5]], dtype=F64)
    model.write(s, u, s2)
    rows = torch.cat([model.llr.inputs[0, :4], model.llr.outputs[0, :4]], -1)
    want = torch.tensor(
        [
            [9.8, 1.0, 0.5, 10.1, 1.2],  # primary 1: unwrapped target
            [-10.2, 1.0, 0.5, -9.9, 1.2],  # its duplicate one period down (= primary 2)
            [-10.2, 1.0, 0.5, -9.9, 1.2],  # primary 2: unwrapped input
            [9.8, 1.0, 0.5, 10.1, 1.2],  # its duplicate (= primary 1)
        ],
        dtype=F64,
    )
    assert model.llr.count.item() == 4
    assert torch.allclose(rows, want, atol=1e-12)


def test_model_seam_backward_crossing_and_margin():
    model = ProcessModel(3, SMALL)
    s = torch.tensor([[-9.9, -1.0], [0.0, 1.0], [9.7, 0.0]], dtype=F64)
    s2 = torch.tensor([[9.8, -1.1], [0.1, 1.0], [9.9, 0.0]], dtype=F64)
    model.write(s, torch.zeros(3, 1, dtype=F64), s2)
    assert model.llr.count.tolist() == [4, 1, 2]
    # Backward crossing: primary 1 = (s + 20, s'), primary 2 = (s, s' − 20).
    assert torch.allclose(model.llr.inputs[0, 0, :2], torch.tensor([10.1, -1.0], dtype=F64))
    assert torch.allclose(model.llr.outputs[0, 0], torch.tensor([9.8, -1.1], dtype=F64))
    assert torch.allclose(model.llr.outputs[0, 2], torch.tensor([-10.2, -1.1], dtype=F64))
    # Within τ of the seam without crossing: one duplicate, one period down.
    assert torch.allclose(model.llr.inputs[2, 1, :2], torch.tensor([-10.3, 0.0], dtype=F64))
    assert torch.allclose(model.llr.outputs[2, 1], torch.tensor([-10.1, 0.0], dtype=F64))


def test_model_query_rewraps_angle_once():
    model = ProcessModel(1, SMALL)
    # An exact affine map that predicts θ' = θ + 1 (no smoothing effect on affine data).
    g = torch.Generator().manual_seed(0)
    for _ in range(20):
        x = torch.rand(1, 3, generator=g, dtype=F64) * torch.tensor([4.0, 1.0, 1.0]) + torch.tensor(
            [7.0, 0.0, 0.0]
        )
        model.llr.insert(x, x[:, :2] + torch.tensor([[1.0, 0.0]], dtype=F64))
    pred = model.query(torch.tensor([[9.5, 0.5]], dtype=F64), torch.zeros(1, 1, dtype=F64))
    assert abs(pred.next_state[0, 0].item() - (10.5 - 20.0)) < 1e-3  # ridge shrinkage only
    # The slopes are returned unchanged by the re-wrap.
    raw = model.llr.query(torch.tensor([[9.5, 0.5, 0.0]], dtype=F64))
    assert torch.equal(pred.slopes, raw.slopes)
