"""The paper-size rows (Wild-Drive-0.5B and -3B: DINOv3 ViT-S/16, VoxelNet, MoRo-Former 5 x 64, Qwen2.5-0.5B / 3B +
LoRA) train two steps through the real entry point, their weights stand-ins written where the real files go: a tiny
random Qwen2 snapshot in ``WEIGHTS/Qwen2.5-{0.5B,3B}-Instruct`` (config.json with the released model's fields and
head grouping, safetensors, tokenizer; the 3B one sharded with an index, as the release is) and a timm DINOv3 weight
file in ``WEIGHTS/vit_small_patch16_dinov3.lvd1689m/model.safetensors``.

VoxelNet keeps the paper's voxels and widths on a 12.8 x 6.4 m patch (``lidar_encoder.point_cloud_range``): on the
full 64 x 48 m range its dense Conv3D middle layers are too slow for a CPU test (docs/voxelnet.md)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

SMALL_LIDAR_RANGE = "[-6.4,0.0,-3.0,6.4,6.4,1.0]"
# The released checkpoints' layouts, shrunk: widths and layer counts small, the head grouping (q / kv heads), tied
# embeddings, dtype and sharding as in their config.json and file lists.
ROWS = {
    "wild_drive_0_5b": dict(
        snapshot="Qwen2.5-0.5B-Instruct",
        model_id="Qwen/Qwen2.5-0.5B-Instruct",
        shard=None,
        dtype="float32",
        shape=dict(
            hidden_size=64,
            intermediate_size=128,
            num_hidden_layers=2,
            num_attention_heads=4,
            num_key_value_heads=2,
            tie_word_embeddings=True,
        ),
    ),
    "wild_drive_3b": dict(  # Qwen2.5-3B-Instruct: 16 query heads on 2 KV heads, max_window_layers 70, bf16, 2 shards
        snapshot="Qwen2.5-3B-Instruct",
        model_id="Qwen/Qwen2.5-3B-Instruct",
        shard="30MB",
        dtype="bfloat16",
        shape=dict(
            hidden_size=128,
            intermediate_size=256,
            num_hidden_layers=2,
            num_attention_heads=16,
            num_key_value_heads=2,
            tie_word_embeddings=True,
            max_window_layers=70,
        ),
    ),
}


def _stand_in_weights(weights: Path, cache: Path, row: dict) -> Path:
    import safetensors.torch
    import timm
    import torch
    from transformers import Qwen2ForCausalLM

    from wild_drive.models.llm.qwen_models import qwen2_config
    from wild_drive.models.llm.qwen_tokenizer import build_qwen2_5_tokenizer

    torch.manual_seed(0)
    snapshot = weights / row["snapshot"]
    llm = Qwen2ForCausalLM(qwen2_config(**row["shape"])).to(getattr(torch, row["dtype"]))
    llm.save_pretrained(snapshot, **({"max_shard_size": row["shard"]} if row["shard"] else {}))
    build_qwen2_5_tokenizer(cache).save_pretrained(snapshot)
    vit = timm.create_model("vit_small_patch16_dinov3", pretrained=False, num_classes=0)
    (weights / "vit_small_patch16_dinov3.lvd1689m").mkdir(parents=True)
    safetensors.torch.save_file(
        vit.state_dict(), str(weights / "vit_small_patch16_dinov3.lvd1689m" / "model.safetensors")
    )
    return snapshot


@pytest.mark.parametrize("experiment", list(ROWS))
def test_the_paper_size_row_trains_two_steps_on_stand_in_weights(experiment: str, tiny_orc2p: Path, tmp_path: Path):
    row = ROWS[experiment]
    weights = tmp_path / "weights"
    snapshot = _stand_in_weights(weights, tmp_path / "cache", row)
    if row["shard"]:
        assert sorted(p.name for p in snapshot.glob("*.safetensors*")) == [
            "model-00001-of-00002.safetensors",
            "model-00002-of-00002.safetensors",
            "model.safetensors.index.json",
        ]
    run = tmp_path / "run"
    args = [
        sys.executable,
        "-m",
        "wild_drive.train",
        f"+experiment={experiment}",
        f"paths.data_dir={tiny_orc2p}",
        f"paths.weights_dir={weights}",
        f"paths.cache_dir={tmp_path / 'cache'}",
        "phase=phase1",
        "test=false",
        "trainer.max_epochs=1",
        "+trainer.limit_train_batches=2",
        "+trainer.limit_val_batches=1",
        "data.batch_size=2",
        "data.num_workers=0",
        "trainer.precision=32-true",
        "trainer.accelerator=cpu",
        "logger=csv",
        "callbacks.progress_bar=null",
        f"lidar_encoder.point_cloud_range={SMALL_LIDAR_RANGE}",
        f"hydra.run.dir={run}",
    ]
    result = subprocess.run(args, capture_output=True, text=True, env={**os.environ, "WANDB_MODE": "offline"})
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-4000:]
    assert f"loaded {row['model_id']} from {snapshot}" in result.stdout + result.stderr
    done = json.loads((run / "phase1" / "done.json").read_text())
    import torch

    checkpoint = torch.load(done["best"], map_location="cpu", weights_only=False)
    assert checkpoint["global_step"] == 2
    components = checkpoint["hyper_parameters"]["components"]
    assert (
        components["camera_encoder"]["name"] == "dinov3_vits16" and components["lidar_encoder"]["name"] == "voxelnet_3d"
    )
    assert (
        components["lidar_encoder"]["voxel_size"] == [0.2, 0.2, 0.4] and components["lidar_encoder"]["fc_width"] == 128
    )
    assert components["bridge"]["queries_per_task"] == 64 and len(components["bridge"]["tasks"]) == 5
    state = checkpoint["state_dict"]
    assert any("lora_A" in k for k in state)  # the LLM trains through LoRA adapters
    assert any(".middle.convs.0.weight" in k for k in state)  # VoxelNet's Conv3D middle layers are in the model
