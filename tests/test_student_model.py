"""The vision student and its loss: the KL against its closed form and torch.distributions, the
latent formula, the prior-only act() (encoder never run), mask tokens, empty clouds, a few
optimisation steps, normalizers and the weights_only state_dict round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch.distributions import Normal, kl_divergence

from dexplore.learn.distill_loss import BetaSchedule, distill_loss, gaussian_kl
from dexplore.learn.student import StudentConfig, StudentPolicy

SMALL = StudentConfig(latent_dim=4, point_feature_dim=8, hidden_dims=(32, 32), sa_npoints=(8, 4), sa_radii=(0.05, 0.1),
                      sa_nsample=(4, 4), sa_mlps=((8,), (16,)), global_mlp=(16,))
GOALS = {"wrist": 3, "fingertips": 5}
B, N, P, Q, A = 5, 24, 7, 11, 6


def make(seed: int = 0, cfg: StudentConfig = SMALL) -> StudentPolicy:
    torch.manual_seed(seed)
    return StudentPolicy(cfg, proprio_dim=P, priv_dim=Q, goal_dims=GOALS, action_dim=A)


def batch(seed: int = 0, b: int = B) -> dict:
    g = torch.Generator().manual_seed(seed)
    mask = torch.rand(b, N, generator=g) < 0.8
    return {"proprio": torch.randn(b, P, generator=g), "points": torch.rand(b, N, 3, generator=g) * 0.1,
            "point_mask": mask, "goals": {k: torch.randn(b, d, generator=g) for k, d in GOALS.items()},
            "goal_mask": torch.rand(b, len(GOALS), generator=g) < 0.5, "priv": torch.randn(b, Q, generator=g),
            "eps": torch.randn(b, SMALL.latent_dim, generator=g)}


def act_args(x: dict) -> tuple:
    return x["proprio"], x["points"], x["point_mask"], x["goals"], x["goal_mask"], x["eps"]


def train_args(x: dict) -> tuple:
    return x["proprio"], x["points"], x["point_mask"], x["goals"], x["goal_mask"], x["priv"], x["eps"]


# -- the loss ------------------------------------------------------------------------------------

def test_gaussian_kl_closed_form_and_torch_distributions():
    # hand-worked: shifted mean, unit variances -> 0.5 mu^2; q = N(0, 1) vs p = N(0, e^2) -> 0.5 (1 + e^-2)
    assert gaussian_kl(torch.tensor([[1.0]]), torch.zeros(1, 1), torch.zeros(1, 1), torch.zeros(1, 1)).item() == 0.5
    v = gaussian_kl(torch.zeros(1, 1), torch.zeros(1, 1), torch.zeros(1, 1), torch.full((1, 1), 2.0)).item()
    assert v == pytest.approx(0.5 * (1 + math.exp(-2)), rel=1e-6)
    g = torch.Generator().manual_seed(0)
    mu_q, lv_q, mu_p, lv_p = (torch.randn(6, 5, generator=g, dtype=torch.float64) for _ in range(4))
    kl = gaussian_kl(mu_q, lv_q, mu_p, lv_p)
    assert kl.shape == (6,) and (kl >= 0).all()
    ref = kl_divergence(Normal(mu_q, (0.5 * lv_q).exp()), Normal(mu_p, (0.5 * lv_p).exp())).sum(-1)
    torch.testing.assert_close(kl, ref)
    # the closed form in NumPy, per element
    q, sq, p, sp = (t.numpy() for t in (mu_q, lv_q, mu_p, lv_p))
    oracle = (np.log(np.exp(sp / 2) / np.exp(sq / 2)) + (np.exp(sq) + (q - p) ** 2) / (2 * np.exp(sp)) - 0.5).sum(-1)
    np.testing.assert_allclose(kl.numpy(), oracle, rtol=1e-12)
    torch.testing.assert_close(gaussian_kl(mu_q, lv_q, mu_q, lv_q), torch.zeros(6, dtype=torch.float64))


def test_distill_loss_hand_worked():
    loss, parts = distill_loss(torch.tensor([[1.0, 2.0], [0.0, 1.0]]), torch.zeros(2, 2), torch.tensor([3.0, 1.0]), 0.5)
    # rec = mean(1 + 4, 1) = 3, kl = mean(3, 1) = 2, loss = 3 + 0.5 * 2 = 4
    assert loss.item() == 4.0 and parts == {"loss": 4.0, "reconstruction": 3.0, "kl": 2.0, "beta": 0.5}
    with pytest.raises(ValueError, match="must be"):
        distill_loss(torch.zeros(2, 3), torch.zeros(2, 2), torch.zeros(2), 0.1)


def test_beta_schedule_raises_beta():
    s = BetaSchedule(start=0.001, end=0.011, ramp=10, warmup=5)
    s.validate()
    assert [s(i) for i in (0, 4, 5)] == [0.001, 0.001, 0.001]
    assert s(10) == pytest.approx(0.006) and s(15) == 0.011 and s(1000) == 0.011
    assert all(s(i) <= s(i + 1) for i in range(30))
    assert BetaSchedule(0.0, 1.0, ramp=0)(0) == 1.0
    with pytest.raises(ValueError, match="start <= end"):
        BetaSchedule(start=0.1, end=0.01).validate()
    with pytest.raises(ValueError, match="ramp"):
        BetaSchedule(ramp=-1).validate()


# -- the model -----------------------------------------------------------------------------------

def test_forward_train_latent_formula_and_kl():
    model, x = make(), batch()
    action, kl = model.forward_train(*train_args(x))
    assert action.shape == (B, A) and kl.shape == (B,)
    # recomposed from the pieces: z = mu_p + mu_q + sigma_q eps, KL(N(mu_p + mu_q, Sq) || N(mu_p, Sp))
    pn, pf = model.observe(x["proprio"], x["points"], x["point_mask"])
    mu_p, lv_p = model.prior_dist(pn, pf)
    mu_q, lv_q = model.encoder_dist(x["priv"])
    z = mu_p + mu_q + (0.5 * lv_q).exp() * x["eps"]
    torch.testing.assert_close(action, model.decode(z, pn, pf, model.goal_input(x["goals"], x["goal_mask"])))
    ref = kl_divergence(Normal(mu_p + mu_q, (0.5 * lv_q).exp()), Normal(mu_p, (0.5 * lv_p).exp())).sum(-1)
    torch.testing.assert_close(kl, ref, rtol=1e-5, atol=1e-6)
    # the sample really moves with eps and with the privileged input
    other = dict(x, eps=x["eps"] + 1.0)
    assert not torch.allclose(model.forward_train(*train_args(other))[0], action)


def test_act_is_the_prior_and_deterministic_given_eps():
    model, x = make(), batch()
    a1, a2 = model.act(*act_args(x)), model.act(*act_args(x))
    assert torch.equal(a1, a2) and a1.shape == (B, A)
    pn, pf = model.observe(x["proprio"], x["points"], x["point_mask"])
    mu_p, lv_p = model.prior_dist(pn, pf)
    goal_in = model.goal_input(x["goals"], x["goal_mask"])
    torch.testing.assert_close(a1, model.decode(mu_p + (0.5 * lv_p).exp() * x["eps"], pn, pf, goal_in))
    zero = model.act(*act_args(dict(x, eps=torch.zeros_like(x["eps"]))))
    torch.testing.assert_close(zero, model.decode(mu_p, pn, pf, goal_in))
    assert not torch.allclose(zero, a1)
    eps = model.sample_eps(3, torch.Generator().manual_seed(4))
    assert eps.shape == (3, SMALL.latent_dim) and torch.equal(eps, model.sample_eps(3, torch.Generator().manual_seed(4)))


def test_act_never_runs_the_encoder():
    model, x = make(), batch()
    calls = []
    model.encoder.register_forward_hook(lambda *_: calls.append(1))
    model.priv_norm.register_forward_hook(lambda *_: calls.append(1))
    before = model.act(*act_args(x))
    before.sum().backward()
    assert not calls
    assert all(p.grad is None for p in model.encoder.parameters())
    assert model.prior[0].weight.grad is not None and model.decoder[0].weight.grad is not None
    with torch.no_grad():
        for p in model.encoder.parameters():
            p.fill_(torch.nan)  # a broken encoder cannot reach act()
    after = model.act(*act_args(x))
    assert torch.equal(after, before.detach())
    model.forward_train(*train_args(x))
    assert calls  # the hook itself works: forward_train does run the encoder


def test_mask_tokens_replace_masked_goals():
    model, x = make(), batch()
    x["goal_mask"] = torch.tensor([[True, False]] * B)  # wrist given, fingertips masked
    with torch.no_grad():
        for t in model.goal_tokens.values():
            t.normal_()
    base = model.act(*act_args(x))
    for garbage in (torch.randn(B, 5) * 100, torch.full((B, 5), torch.nan)):
        masked_changed = dict(x, goals=dict(x["goals"], fingertips=garbage))
        out = model.act(*act_args(masked_changed))
        assert torch.equal(out, base)  # a masked goal's values never reach the output
    given_changed = dict(x, goals=dict(x["goals"], wrist=x["goals"]["wrist"] + 0.5))
    assert not torch.allclose(model.act(*act_args(given_changed)), base)
    # unmasking fingertips now lets its values through
    x2 = dict(x, goal_mask=torch.ones(B, 2, dtype=torch.bool))
    y = model.act(*act_args(x2))
    moved = dict(x2["goals"], fingertips=x2["goals"]["fingertips"] + 0.5)
    assert not torch.allclose(model.act(*act_args(dict(x2, goals=moved))), y)
    # the token is what a masked row sees: changing it changes those rows only
    with torch.no_grad():
        model.goal_tokens["fingertips"].add_(1.0)
    assert not torch.allclose(model.act(*act_args(x)), base)
    assert torch.equal(model.act(*act_args(x2)), y)
    # per row: in one batch, only the rows that are given fingertips see their values
    rows = torch.tensor([True, False, True, False, False])
    x3 = dict(x, goal_mask=torch.stack([torch.ones(B, dtype=torch.bool), rows], 1))
    y3 = model.act(*act_args(x3))
    z3 = model.act(*act_args(dict(x3, goals=dict(x3["goals"], fingertips=x3["goals"]["fingertips"] + 0.5))))
    assert torch.equal(z3[~rows], y3[~rows]) and not torch.allclose(z3[rows], y3[rows])


def test_empty_cloud_gives_finite_outputs():
    model, x = make(), batch()
    x["point_mask"] = torch.zeros(B, N, dtype=torch.bool)
    x["point_mask"][0, :2] = True  # one cloud with fewer valid points than centroids
    x["points"] = torch.where(x["point_mask"][..., None], x["points"], torch.nan)
    action, kl = model.forward_train(*train_args(x))
    assert torch.isfinite(action).all() and torch.isfinite(kl).all()
    assert torch.isfinite(model.act(*act_args(x))).all()
    (action.sum() + kl.sum()).backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)


def test_a_few_steps_lower_the_distillation_loss():
    model, x = make(), batch(b=16)
    teacher = torch.tanh(x["priv"][:, :A] + 0.5 * x["proprio"][:, :A])  # needs priv: the encoder must help
    model.update_normalizers(x["proprio"], x["priv"], x["goals"])
    opt = torch.optim.Adam(model.parameters(), lr=5e-3)
    losses = []
    for _ in range(25):
        action, kl = model.forward_train(*train_args(x))
        loss, parts = distill_loss(action, teacher, kl, beta=1e-3)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(parts["reconstruction"])
    assert losses[-1] < 0.2 * losses[0], losses


def test_normalizers_and_state_dict_round_trip(tmp_path):
    model, x = make(), batch()
    raw = model.act(*act_args(x))
    model.update_normalizers(x["proprio"] * 3 + 1, x["priv"], x["goals"])
    normalized = model.act(*act_args(x))
    assert not torch.allclose(raw, normalized)  # the statistics are used
    torch.save({"spec": model.spec(), "state": model.state_dict()}, tmp_path / "s.pt")
    blob = torch.load(tmp_path / "s.pt", weights_only=True)
    assert {"proprio_norm.mean", "priv_norm.count", "goal_norms.wrist.m2", "goal_tokens.fingertips"} <= set(blob["state"])
    loaded = StudentPolicy.from_spec(blob["spec"])
    assert loaded.cfg == SMALL and loaded.goal_names == ("wrist", "fingertips")
    assert not torch.allclose(loaded.act(*act_args(x)), normalized)  # a fresh model differs ...
    loaded.load_state_dict(blob["state"])
    assert torch.equal(loaded.act(*act_args(x)), normalized)  # ... the loaded one is the same
    a1, kl1 = model.forward_train(*train_args(x))
    a2, kl2 = loaded.forward_train(*train_args(x))
    assert torch.equal(a1, a2) and torch.equal(kl1, kl2)
    off = make(cfg=StudentConfig(**{**SMALL.__dict__, "normalize_obs": False}))
    before = off.act(*act_args(x))
    off.update_normalizers(x["proprio"] * 3 + 1, x["priv"], x["goals"])
    assert torch.equal(off.act(*act_args(x)), before)


def test_bad_config_and_shapes_raise_one_line():
    with pytest.raises(ValueError, match="sa_radii"):
        StudentConfig(sa_radii=(0.04, 0.0)).validate()
    with pytest.raises(ValueError, match="as many"):
        StudentConfig(sa_npoints=(128,)).validate()
    with pytest.raises(ValueError, match="activation"):
        StudentConfig(activation="gelu").validate()
    with pytest.raises(ValueError, match="unknown fields"):
        StudentConfig.from_dict({"latent_dims": 3})
    with pytest.raises(ValueError, match="identifier"):
        StudentPolicy(SMALL, P, Q, {"wrist.pos": 3}, A)
    model, x = make(), batch()
    with pytest.raises(ValueError, match="goal_mask"):
        model.act(*act_args(dict(x, goal_mask=x["goal_mask"][:, :1])))
    with pytest.raises(ValueError, match="goals must be"):
        model.act(*act_args(dict(x, goals={"wrist": x["goals"]["wrist"]})))
    with pytest.raises(ValueError, match="priv"):
        model.forward_train(*train_args(dict(x, priv=x["priv"][:, :3])))
