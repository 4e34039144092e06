"""What phase 1 trains with the frozen pretrained camera encoder (DINOv3): its ViT never, its projection to
``model_dim`` always (else a random matrix would sit between the ViT and the bridge), the LiDAR encoder as usual."""

from __future__ import annotations

import pytest
import torch

from wild_drive.training.module import WildDriveModule

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


@pytest.fixture(scope="module")
def module(smoke_components):
    torch.manual_seed(0)
    components = smoke_components("camera_encoder=dinov3_vits16", "camera_encoder.init=random")
    return WildDriveModule(components=components, phase=1)


def test_frozen_pretrained_camera_trains_only_its_projection(module, tiny_orc2p):
    from wild_drive.data.collate import collate
    from wild_drive.data.dataset import ORC2PDataset

    camera, lidar = module.model.camera_encoder, module.model.lidar_encoder
    assert camera.frozen and not isinstance(camera.proj, torch.nn.Identity)
    assert module.pretrained_frozen() == [camera] and module.encoders() == [lidar]
    assert not any(p.requires_grad for p in camera.vit.parameters())
    assert all(p.requires_grad for p in camera.proj.parameters())
    assert all(p.requires_grad for p in lidar.parameters())
    module.train()
    assert not camera.training and not camera.vit.training  # kept in eval mode

    dataset = ORC2PDataset(tiny_orc2p / "orc2p" / "training.jsonl")
    module.model.set_routing("all")
    losses = module.model(collate([dataset[0], dataset[1]])).losses
    sum(losses.values()).backward()
    assert camera.proj.weight.grad is not None and camera.proj.weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in camera.vit.parameters())
    trainable = {id(p) for p in module.parameters() if p.requires_grad}
    assert {id(p) for p in camera.proj.parameters()} <= trainable


def test_fixed_encoders_hold_the_projection_and_never_free_the_vit(smoke_components, at_epoch):
    torch.manual_seed(0)
    components = smoke_components("camera_encoder=dinov3_vits16", "camera_encoder.init=random")
    module = WildDriveModule(components=components, phase=1, phase1_encoder_epochs=1, phase1_freeze_encoders=True)
    camera, lidar = module.model.camera_encoder, module.model.lidar_encoder
    for epoch, fixed in ((0, False), (1, True), (0, False)):  # the warm-up, fixed encoders, a resume into the warm-up
        at_epoch(module, epoch).on_train_epoch_start()
        assert all(p.requires_grad != fixed for p in [*camera.proj.parameters(), *lidar.parameters()]), epoch
        assert not any(p.requires_grad for p in camera.vit.parameters()), epoch
