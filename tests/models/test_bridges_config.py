"""Every encoder and bridge option of conf/ composes with train.yaml and builds through the registry."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir

from wild_drive import registry
from wild_drive.config import config_dir

OPTIONS = [
    ("tiny", "voxelnet_small", "moroformer_tiny"),
    ("tiny", "voxelnet_small", "qformer_tiny"),
    ("tiny", "voxelnet_small", "mlp"),
    ("dinov3_vits16", "voxelnet", "moroformer"),
    ("dinov3_vits16", "voxelnet", "qformer"),
]


def compose_train(overrides):
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose(config_name="train", overrides=overrides)


def test_registered_names():
    assert {"tiny_cnn", "dinov3_vits16"} <= set(registry.names("camera_encoder"))
    assert "voxelnet" in registry.names("lidar_encoder")
    assert {"mlp", "qformer", "moroformer"} <= set(registry.names("bridge"))


@pytest.mark.parametrize("camera, lidar, bridge", OPTIONS)
def test_config_options_build(camera, lidar, bridge):
    overrides = [f"camera_encoder={camera}", f"lidar_encoder={lidar}", f"bridge={bridge}", "logger=csv"]
    if camera == "dinov3_vits16":
        overrides.append("camera_encoder.init=random")
    cfg = compose_train(overrides)
    camera_encoder = registry.build("camera_encoder", cfg.camera_encoder)
    lidar_encoder = registry.build("lidar_encoder", cfg.lidar_encoder)
    built = registry.build("bridge", cfg.bridge, in_dim=cfg.model_dim, d_llm=64)
    assert camera_encoder.out_dim == lidar_encoder.out_dim == cfg.model_dim
    assert sum(p.numel() for p in built.parameters()) > 0
    if bridge.startswith("moroformer"):
        assert built.routing == "all" and built.num_queries == 5 * cfg.bridge.queries_per_task


def test_dinov3_config_points_at_the_weights_dir():
    cfg = compose_train(["camera_encoder=dinov3_vits16", "logger=csv"])
    assert str(cfg.camera_encoder.weights).startswith(str(cfg.paths.weights_dir))
    assert cfg.camera_encoder.init == "pretrained" and cfg.camera_encoder.frozen


def test_qformer_has_as_many_queries_as_moroformer():
    for q, m in (("qformer", "moroformer"), ("qformer_tiny", "moroformer_tiny")):
        qcfg = compose_train([f"bridge={q}", "logger=csv"]).bridge
        mcfg = compose_train([f"bridge={m}", "logger=csv"]).bridge
        assert qcfg.num_queries == len(mcfg.tasks) * mcfg.queries_per_task
