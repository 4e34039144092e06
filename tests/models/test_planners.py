"""Planners: shapes, the winning mode each loss trains, hand-computed losses, masks, learning."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from wild_drive.models.planners import BUILTIN_MODULES
from wild_drive.models.planners.base import Planner
from wild_drive.models.planners.covernet import CoverNetPlanner, lattice_loss
from wild_drive.models.planners.gru import GRUPlanner
from wild_drive.models.planners.losses import winner_takes_all
from wild_drive.models.planners.mtp import MTPPlanner, mtp_best_mode, mtp_loss
from wild_drive.models.planners.multipath import MultiPathPlanner, anchor_loss

T = 4


def straight(speed: float, lateral: float = 0.0) -> torch.Tensor:
    """(T, 2) waypoints at 1, 2, 5, 10 s: x lateral drift, y forward."""
    t = torch.tensor([1.0, 2.0, 5.0, 10.0])
    return torch.stack([lateral * t, speed * t], dim=-1)


SET = torch.stack([straight(1.0), straight(2.0, 0.3), straight(2.0, -0.3), straight(0.0)])  # (4, T, 2)


def make(name: str, context_dim: int = 16) -> Planner:
    if name == "gru":
        return GRUPlanner(context_dim=context_dim, num_modes=3, latent_dim=32, hidden_dim=32)
    if name == "mtp":
        return MTPPlanner(context_dim=context_dim, num_modes=3, hidden_dim=32, no_candidate="nearest")
    if name == "covernet":
        return CoverNetPlanner(context_dim=context_dim, trajectory_set=SET.numpy(), hidden_dim=32)
    return MultiPathPlanner(context_dim=context_dim, anchors=SET.numpy(), hidden_dim=32)


NAMES = ["gru", "mtp", "covernet", "multipath"]


def test_every_planner_module_is_listed_for_discovery():
    assert set(BUILTIN_MODULES) == {f"wild_drive.models.planners.{n}" for n in NAMES}
    assert {make(n).registry_name for n in NAMES} == set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_shapes(name):
    planner = make(name, context_dim=24)
    pred = planner(torch.randn(5, 24))
    modes = 3 if name in ("gru", "mtp") else len(SET)
    assert pred["trajs"].shape == (5, modes, T, 2) and pred["logits"].shape == (5, modes)
    assert Planner.best_mode(pred).shape == (5, T, 2)
    with pytest.raises(ValueError, match="context must be"):
        planner(torch.randn(5, 23))


@pytest.mark.parametrize("name", NAMES)
def test_mode_scores_follow_the_context(name):
    """With generic weights (all drawn at random: MultiPath's head starts at zero), two frames with different
    contexts get different mode probabilities; a score head that adds the same context term to every mode's logit
    gives every frame the same ones, whatever its weights."""
    torch.manual_seed(0)
    planner = make(name)
    with torch.no_grad():
        for parameter in planner.parameters():
            parameter.normal_(0.0, 0.3)
    probs = planner(torch.randn(2, 16))["logits"].softmax(-1)  # (2, M)
    assert (probs[0] - probs[1]).abs().max() > 1e-3, probs


@pytest.mark.parametrize("name", NAMES)
def test_loss_decreases_on_a_fixed_set(name):
    torch.manual_seed(0)
    planner = make(name)
    context = torch.randn(8, 16)
    target = SET[torch.arange(8) % 4] + 0.1 * torch.randn(8, T, 2)
    mask = torch.ones(8, T, dtype=torch.bool)
    mask[0, 2:] = False
    optimiser = torch.optim.Adam(planner.parameters(), lr=3e-3)
    first = float(planner.loss(planner(context), target, mask).detach())
    for _ in range(100):
        loss = planner.loss(planner(context), target, mask)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    assert float(loss.detach()) < 0.5 * first


@pytest.mark.parametrize("name", NAMES)
def test_masked_steps_and_empty_samples_are_ignored(name):
    torch.manual_seed(0)
    planner = make(name)
    pred = planner(torch.randn(3, 16))
    target = SET[:3] + 0.2 * torch.arange(1, 4.0)[:, None, None]  # off every mode / anchor by a different amount
    mask = torch.tensor([[True, True, False, False], [True] * 4, [False] * 4])
    loss = planner.loss(pred, target, mask)
    changed = target.clone()
    changed[0, 2:] += 50.0  # beyond sample 0's sequence end
    changed[2] += 50.0  # sample 2 has no valid step at all
    assert torch.allclose(planner.loss(pred, changed, mask), loss)
    only_valid = planner.loss({k: v[1:2] for k, v in pred.items()}, target[1:2], mask[1:2])
    assert not torch.allclose(only_valid, loss)  # sample 0 does count
    none = planner.loss(pred, target, torch.zeros_like(mask))
    assert float(none.detach()) == 0.0
    none.backward()  # still part of the graph


def test_winner_takes_all_trains_only_the_closest_mode():
    target = straight(2.0)[None]  # (1, T, 2)
    trajs = torch.stack([straight(1.0), straight(2.1), straight(0.0)])[None].requires_grad_(True)  # mode 1 wins
    logits = torch.zeros(1, 3, requires_grad=True)
    mask = torch.ones(1, T, dtype=torch.bool)
    loss = winner_takes_all({"trajs": trajs, "logits": logits}, target, mask)
    loss.backward()
    assert trajs.grad[0, 1].abs().sum() > 0 and trajs.grad[0, [0, 2]].abs().sum() == 0
    expected = (0.1 * torch.tensor([1.0, 2.0, 5.0, 10.0])).square().mean() + math.log(3.0)  # L2 + CE(uniform)
    torch.testing.assert_close(loss, expected)
    assert logits.grad[0, 1] < 0  # the winner's score is pushed up


def test_mtp_best_mode_uses_the_angle_before_the_distance():
    target = torch.tensor([[[0.0, 1.0], [0.0, 2.0]]])  # straight ahead, end (0, 2)
    trajs = torch.tensor(
        [
            [
                [[0.1, 1.0], [0.5, 2.0]],  # closest by distance, but ~14 degrees off
                [[0.0, 3.0], [0.0, 6.0]],  # 0 degrees, far
                [[0.0, 1.5], [0.05, 3.0]],  # ~1 degree, nearer than mode 1: the pick
            ]
        ]
    )
    mask = torch.ones(1, 2, dtype=torch.bool)
    best = mtp_best_mode(trajs, target, mask, angle_threshold_degrees=5.0, no_candidate="nearest")
    assert best.tolist() == [2]
    wide = mtp_best_mode(trajs, target, mask, angle_threshold_degrees=20.0, no_candidate="nearest")
    assert wide.tolist() == [0]
    # The end point is the last *valid* step: with step 1 masked, mode 0's (0.1, 1.0) is ~5.7 degrees off.
    short = mtp_best_mode(
        trajs, target, torch.tensor([[True, False]]), angle_threshold_degrees=6.0, no_candidate="nearest"
    )
    assert short.tolist() == [0]


def test_mtp_loss_matches_a_hand_computation():
    target = torch.tensor([[[0.0, 1.0], [0.0, 2.0]]])
    trajs = torch.tensor([[[[0.0, 1.5], [0.0, 4.0]], [[2.0, 0.0], [3.0, 0.0]]]])  # mode 0 at 0 deg, mode 1 at 90
    logits = torch.tensor([[0.5, 1.5]])
    loss = mtp_loss({"trajs": trajs, "logits": logits}, target, torch.ones(1, 2, dtype=torch.bool))
    # smooth-L1 over the 4 coordinates of mode 0: diffs 0, 0.5, 0, 2.0 -> 0, 0.125, 0, 1.5
    regression = (0.0 + 0.5 * 0.5**2 + 0.0 + (2.0 - 0.5)) / 4
    classification = -math.log(math.exp(0.5) / (math.exp(0.5) + math.exp(1.5)))
    assert float(loss) == pytest.approx(classification + regression, rel=1e-6)


def test_covernet_loss_is_cross_entropy_to_the_nearest_member():
    target = torch.stack([straight(1.9, 0.25), straight(0.1)])  # nearest: member 1, member 3
    logits = torch.tensor([[0.0, 1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0]])
    loss = lattice_loss(logits, SET, target, torch.ones(2, T, dtype=torch.bool))
    log_p = torch.log_softmax(logits, dim=-1)
    expected = -(log_p[0, 1] + log_p[1, 3]) / 2
    assert float(loss) == pytest.approx(float(expected), rel=1e-6)
    planner = make("covernet")
    pred = planner(torch.randn(2, 16))
    assert torch.equal(pred["trajs"][0], SET) and torch.equal(pred["trajs"][1], SET)
    negative = CoverNetPlanner(context_dim=4, trajectory_set=SET.numpy(), hidden_dim=8)
    assert (negative(torch.randn(64, 4))["logits"] < 0).any()  # no ReLU on the logits


def test_multipath_regresses_the_nearest_anchor():
    planner = make("multipath")
    pred = planner(torch.randn(1, 16))
    torch.testing.assert_close(pred["trajs"][0], SET)  # zero-initialised residuals start at the anchors
    target = (SET[2] + 0.2)[None]
    trajs = (SET[None] + 0.0).requires_grad_(True)
    loss = anchor_loss({"trajs": trajs, "logits": torch.zeros(1, 4)}, SET, target, torch.ones(1, T, dtype=torch.bool))
    loss.backward()
    assert trajs.grad[0, 2].abs().sum() > 0 and trajs.grad[0, [0, 1, 3]].abs().sum() == 0
    assert float(loss.detach()) == pytest.approx(2 * 0.2**2 + math.log(4.0), rel=1e-5)


def test_trajectory_set_from_a_npy_path_and_bad_shapes(tmp_path):
    path = tmp_path / "set.npy"
    np.save(path, SET.numpy())
    planner = CoverNetPlanner(context_dim=8, trajectory_set=str(path))
    assert torch.equal(planner.lattice, SET) and planner.num_modes == 4
    with pytest.raises(ValueError, match=r"\(K, 4, 2\)"):
        CoverNetPlanner(context_dim=8, trajectory_set=SET[:, :3].numpy())
    with pytest.raises(FileNotFoundError, match="no file"):
        MultiPathPlanner(context_dim=8, anchors=str(tmp_path / "absent.npy"))
    with pytest.raises(ValueError, match="required"):
        CoverNetPlanner(context_dim=8, trajectory_set=None)


def test_gru_rollout_uses_the_horizon_gaps():
    planner = GRUPlanner(context_dim=8, num_modes=2, latent_dim=8, hidden_dim=8, horizons=(0.5, 1.0, 3.0))
    torch.testing.assert_close(planner.time_steps, torch.tensor([0.5, 0.5, 2.0]))
    assert planner(torch.randn(2, 8))["trajs"].shape == (2, 2, 3, 2)


@pytest.mark.parametrize("name", NAMES)
def test_built_by_name_from_its_config(name, tmp_path):
    from omegaconf import OmegaConf

    from wild_drive import registry
    from wild_drive.config import config_dir

    cfg = OmegaConf.load(f"{config_dir()}/planner/{name}.yaml")
    assert cfg.name == name
    if name in ("covernet", "multipath"):  # the builder saves these next to the benchmark
        path = tmp_path / "set.npy"
        np.save(path, SET.numpy())
        cfg["trajectory_set" if name == "covernet" else "anchors"] = str(path)
    planner = registry.build("planner", cfg, context_dim=12)
    assert isinstance(planner, registry.base_class("planner")) and planner.horizons == (1.0, 2.0, 5.0, 10.0)
    assert planner(torch.randn(2, 12))["trajs"].shape[-2:] == (T, 2)


def test_epsilon_cover_covers_every_complete_future():
    from wild_drive.models.planners.trajectory_set import epsilon_cover

    generator = torch.Generator().manual_seed(0)
    futures = SET[torch.arange(40) % 4] + 0.2 * torch.randn(40, T, 2, generator=generator)
    mask = torch.ones(40, T, dtype=torch.bool)
    mask[0, 3] = False  # incomplete futures are not candidates
    futures[0] += 100.0
    cover = torch.as_tensor(epsilon_cover(futures.numpy(), epsilon=2.0, mask=mask.numpy()))
    assert 4 <= cover.shape[0] < 40 and cover.shape[1:] == (T, 2)
    worst = torch.linalg.vector_norm(futures[1:, None] - cover[None], dim=-1).amax(-1).amin(-1)  # (39,)
    assert (worst <= 2.0).all()
    assert (torch.linalg.vector_norm(cover - futures[0], dim=-1).amax(-1) > 50).all()


def test_kmeans_finds_the_clusters():
    from wild_drive.build.trajectory_set import kmeans_anchors

    generator = torch.Generator().manual_seed(0)
    futures = SET[torch.arange(80) % 4] + 0.05 * torch.randn(80, T, 2, generator=generator)
    centres = torch.as_tensor(kmeans_anchors(futures.numpy(), k=4, seed=0))
    nearest = torch.linalg.vector_norm(SET[:, None] - centres[None], dim=-1).mean(-1).amin(-1)  # (4,)
    assert (nearest < 0.1).all()
    with pytest.raises(ValueError, match="full-horizon waypoints"):
        kmeans_anchors(futures[:0].numpy(), k=4)
