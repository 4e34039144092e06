"""SceneFeatures / encode_scene: the fused token sequence, availability masks, missing encoders."""

from __future__ import annotations

import pytest
import torch

from _scenes import calibration
from wild_drive import registry
from wild_drive.batch import Batch
from wild_drive.models.scene import CAMERA, LIDAR, encode_scene, scene_features


def make_batch(batch=2, camera_present=None, lidar_present=None) -> Batch:
    cam_K, cam_RT = calibration(batch)
    points = torch.randn(batch, 500, 4) * torch.tensor([10.0, 10.0, 0.5, 0.2]) + torch.tensor([0.0, 15.0, -1.0, 0.5])
    return Batch(
        image=torch.rand(batch, 3, 144, 256),
        points=points,
        points_mask=torch.ones(batch, 500, dtype=torch.bool),
        cam_K=cam_K,
        cam_RT=cam_RT,
        camera_present=torch.ones(batch, dtype=torch.bool) if camera_present is None else camera_present,
        lidar_present=torch.ones(batch, dtype=torch.bool) if lidar_present is None else lidar_present,
        waypoints=torch.zeros(batch, 4, 2),
        waypoint_mask=torch.ones(batch, 4, dtype=torch.bool),
        velocity=torch.zeros(batch, 2),
        action=torch.zeros(batch, dtype=torch.long),
        caption=[""] * batch,
        labels=[{}] * batch,
        sequence=["s"] * batch,
        timestamp=[0] * batch,
        weather=["sunny"] * batch,
        illumination=["daytime"] * batch,
    )


@pytest.fixture(scope="module")
def encoders():
    camera = registry.build("camera_encoder", {"name": "tiny_cnn"}, out_dim=16).eval()
    lidar = registry.build(
        "lidar_encoder",
        {
            "name": "voxelnet",
            "point_cloud_range": [-24, -8, -3, 24, 40, 1],
            "voxel_size": [0.5, 0.5, 0.5],
            "vfe_widths": [8, 16],
            "bev_widths": [16, 16, 16],
        },
        out_dim=16,
    ).eval()
    return camera, lidar


def test_fused_sequence_is_lidar_then_camera(encoders):
    camera, lidar = encoders
    batch = make_batch(camera_present=torch.tensor([True, False]))
    with torch.no_grad():
        scene = encode_scene(camera, lidar, batch)
        bev, image = lidar(batch.points, batch.points_mask), camera(batch.image)
    assert scene.lidar_grid == (24, 24) and scene.camera_grid == (9, 16)
    assert scene.fused_tokens.shape == (2, 24 * 24 + 9 * 16, 16)
    torch.testing.assert_close(scene.fused_tokens[:, : 24 * 24], bev.reshape(2, -1, 16))
    torch.testing.assert_close(scene.fused_tokens[:, 24 * 24 :].reshape(2, 9, 16, 16), image)
    assert (scene.token_modality[: 24 * 24] == LIDAR).all() and (scene.token_modality[24 * 24 :] == CAMERA).all()
    # token -> grid coordinate maps, row-major
    assert scene.camera_coords[17].tolist() == [1.0, 1.0] and scene.lidar_coords[25].tolist() == [1.0, 1.0]
    # the absent camera of sample 1 is masked, its LiDAR is not
    assert scene.camera_valid[0].all() and not scene.camera_valid[1].any()
    assert scene.lidar_valid.all()
    # BEV projection follows the encoder's grid
    torch.testing.assert_close(
        scene.project_to_bev(torch.tensor([[[0.0, 16.0, 0.0]]]).expand(2, 1, 3)),
        lidar.metric_to_bev(torch.tensor([[0.0, 16.0]])).expand(2, 1, 2),
    )


@pytest.mark.parametrize("which", ["camera", "lidar"])
def test_a_missing_encoder_gives_zero_tokens_of_that_modality(encoders, which):
    camera, lidar = encoders
    batch = make_batch()
    with torch.no_grad():
        scene = encode_scene(None if which == "camera" else camera, None if which == "lidar" else lidar, batch)
    if which == "camera":
        assert scene.num_camera == 0 and scene.num_lidar == 576 and not scene.camera_present.any()
    else:
        assert scene.num_lidar == 0 and scene.num_camera == 144 and not scene.lidar_present.any()
        assert torch.isnan(scene.project_to_bev(torch.zeros(2, 3, 3))).all()
    assert scene.fused_tokens.shape[1] == scene.fused_valid.shape[1] == scene.num_lidar + scene.num_camera
    for name in ("mlp", "qformer", "moroformer"):
        cfg = {"name": name} if name == "mlp" else {"name": name, "dim": 32, "heads": 2}
        if name == "moroformer":
            cfg.update(queries_per_task=4, expert_layers=1, compressed_tokens=1, routing="hard")
        if name == "qformer":
            cfg.update(num_queries=8, layers=1)
        out = registry.build("bridge", cfg, in_dim=16, d_llm=24).eval()(scene)
        assert torch.isfinite(out.tokens).all() and out.mask.any(), name


def test_scene_features_rejects_bad_input():
    k, rt = calibration(1)
    with pytest.raises(ValueError, match="at least one"):
        scene_features(
            lidar_bev=None,
            camera_features=None,
            cam_K=k,
            cam_RT=rt,
            lidar_present=torch.ones(1, dtype=torch.bool),
            camera_present=torch.ones(1, dtype=torch.bool),
        )
    with pytest.raises(ValueError, match="width"):
        scene_features(
            lidar_bev=torch.zeros(1, 2, 2, 8),
            camera_features=torch.zeros(1, 2, 2, 4),
            cam_K=k,
            cam_RT=rt,
            lidar_present=torch.ones(1, dtype=torch.bool),
            camera_present=torch.ones(1, dtype=torch.bool),
            point_cloud_range=(0, 0, 0, 1, 1, 1),
            bev_cell=0.5,
        )
