"""The paper-size row (Wild-Drive-0.5B: DINOv3 ViT-S/16, VoxelNet, MoRo-Former 5 x 64, Qwen2.5-0.5B + LoRA) trains two
steps through the real entry point, its weights stand-ins written where the real files go: a tiny random Qwen2
snapshot (config.json, model.safetensors, tokenizer) in ``WEIGHTS/Qwen2.5-0.5B-Instruct`` and a timm DINOv3 weight
file in ``WEIGHTS/vit_small_patch16_dinov3.lvd1689m/model.safetensors``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


def _stand_in_weights(weights: Path, cache: Path) -> None:
    import safetensors.torch
    import timm
    import torch
    from transformers import Qwen2ForCausalLM

    from wild_drive.models.llm.qwen_models import qwen2_config
    from wild_drive.models.llm.qwen_tokenizer import build_qwen2_5_tokenizer

    torch.manual_seed(0)
    snapshot = weights / "Qwen2.5-0.5B-Instruct"
    llm = Qwen2ForCausalLM(qwen2_config(hidden_size=64, intermediate_size=128, num_hidden_layers=2, num_attention_heads=4,
                                        num_key_value_heads=2, tie_word_embeddings=True))
    llm.save_pretrained(snapshot)
    build_qwen2_5_tokenizer(cache).save_pretrained(snapshot)
    vit = timm.create_model("vit_small_patch16_dinov3", pretrained=False, num_classes=0)
    (weights / "vit_small_patch16_dinov3.lvd1689m").mkdir(parents=True)
    safetensors.torch.save_file(vit.state_dict(), str(weights / "vit_small_patch16_dinov3.lvd1689m" / "model.safetensors"))


def test_the_paper_size_row_trains_two_steps_on_stand_in_weights(tiny_orc2p: Path, tmp_path: Path):
    weights = tmp_path / "weights"
    _stand_in_weights(weights, tmp_path / "cache")
    run = tmp_path / "run"
    args = [sys.executable, "-m", "wild_drive.train", "+experiment=wild_drive_0_5b", f"paths.data_dir={tiny_orc2p}",
            f"paths.weights_dir={weights}", f"paths.cache_dir={tmp_path / 'cache'}", "phase=phase1", "test=false",
            "trainer.max_epochs=1", "+trainer.limit_train_batches=2", "+trainer.limit_val_batches=1", "data.batch_size=2",
            "data.num_workers=0", "trainer.precision=32-true", "trainer.accelerator=cpu", "logger=csv",
            "callbacks.progress_bar=null", f"hydra.run.dir={run}"]
    result = subprocess.run(args, capture_output=True, text=True, env={**os.environ, "WANDB_MODE": "offline"})
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-4000:]
    assert "loaded Qwen/Qwen2.5-0.5B-Instruct from " + str(weights / "Qwen2.5-0.5B-Instruct") in result.stdout + result.stderr
    done = json.loads((run / "phase1" / "done.json").read_text())
    import torch

    checkpoint = torch.load(done["best"], map_location="cpu", weights_only=False)
    assert checkpoint["global_step"] == 2
    components = checkpoint["hyper_parameters"]["components"]
    assert components["camera_encoder"]["name"] == "dinov3_vits16" and components["lidar_encoder"]["name"] == "voxelnet"
    assert components["bridge"]["queries_per_task"] == 64 and len(components["bridge"]["tasks"]) == 5
    state = checkpoint["state_dict"]
    assert any("lora_A" in k for k in state)  # the LLM trains through LoRA adapters
