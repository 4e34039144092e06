"""The GPU check (issue 50, point 6): the paper-size rows on stand-in weights at the released shapes, one JSON file.

    python benchmarks/device_check.py --out device_check.json [--sizes 0_5b 3b] [--steps 5] [--repeats 3]
    python benchmarks/device_check.py --tiny --out /tmp/check.json     # the CPU test's size: minutes -> seconds

Stand-in weights are written where the real files go (``WEIGHTS/Qwen2.5-{0.5B,3B}-Instruct``: a random Qwen2 snapshot
at the released config's shape, bf16, the 3B one sharded with an index as the release is, and its tokenizer;
``WEIGHTS/vit_small_patch16_dinov3.lvd1689m/model.safetensors``: a random timm DINOv3 ViT-S/16), so the experiments
load through their real ``init: pretrained`` path. Per size:

* ``train``: phase-1 training steps per second (``WildDriveModule.training_step``, AdamW over what phase 1 trains:
  LoRA, bridge, planner, LiDAR encoder, the camera projection) under bf16 autocast, and the peak memory
  (CUDA: ``max_memory_allocated``; CPU: the process's peak resident set, which includes everything before);
* ``inference``: seconds per stage of ``predict`` at batch 1 with structured decoding (``inference/timing.py``), bf16,
  then with ``quantize=nf4`` where bitsandbytes and CUDA are there (else a printed reason in ``skipped``);

and the tiny suite's training step (``wild_drive_tiny``, its batch size). Batches are synthetic (the size's native
image and LiDAR sweep, ``inference/bench.py``), with a rendered caption and full waypoints so every loss runs.
``--tiny``: stand-ins at a toy shape, a small image, LiDAR range and sweep, two steps: what CI runs on a CPU.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import torch

PAPER_S_PER_SAMPLE = {"0_5b": 1.271, "0_5b_4bit": 0.542, "3b": 4.075, "3b_4bit": 1.653}  # RTX 4090, the paper
SNAPSHOTS = {
    "0_5b": ("Qwen2.5-0.5B-Instruct", "Qwen/Qwen2.5-0.5B-Instruct", None),
    "3b": ("Qwen2.5-3B-Instruct", "Qwen/Qwen2.5-3B-Instruct", "2GB"),
}  # (folder, model id, shard size)
TINY_SHAPE = dict(
    hidden_size=64,
    intermediate_size=128,
    num_hidden_layers=2,
    num_attention_heads=4,
    num_key_value_heads=2,
    tie_word_embeddings=True,
)
TINY_OVERRIDES = ["lidar_encoder.point_cloud_range=[-6.4,0.0,-3.0,6.4,6.4,1.0]"]
TINY_INPUT = ((96, 160), 3000)  # image (H, W), LiDAR points of a sweep


def write_stand_ins(weights: Path, cache: Path, size: str, *, tiny: bool) -> None:
    """A random Qwen2 snapshot at the released shape (``TINY_SHAPE`` with ``tiny``) and a DINOv3 weight file."""
    import safetensors.torch
    import timm
    from transformers import Qwen2ForCausalLM

    from wild_drive.models.llm.qwen_models import QWEN2_5_SHAPES, qwen2_config
    from wild_drive.models.llm.qwen_tokenizer import build_qwen2_5_tokenizer

    folder, model_id, shard = SNAPSHOTS[size]
    snapshot = weights / folder
    if not (snapshot / "config.json").exists():
        torch.manual_seed(0)
        shape = TINY_SHAPE if tiny else QWEN2_5_SHAPES[model_id]
        llm = Qwen2ForCausalLM(qwen2_config(**shape)).to(torch.bfloat16)
        llm.save_pretrained(snapshot, **({"max_shard_size": shard} if shard and not tiny else {}))
        build_qwen2_5_tokenizer(cache).save_pretrained(snapshot)
        del llm
    vit_file = weights / "vit_small_patch16_dinov3.lvd1689m" / "model.safetensors"
    if not vit_file.exists():
        vit = timm.create_model("vit_small_patch16_dinov3", pretrained=False, num_classes=0)
        vit_file.parent.mkdir(parents=True, exist_ok=True)
        safetensors.torch.save_file(vit.state_dict(), str(vit_file))


def compose_experiment(experiment: str, overrides: list[str]) -> Any:
    from hydra import compose, initialize_config_dir

    from wild_drive.config import config_dir

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose("train", overrides=[f"+experiment={experiment}", "logger=csv", *overrides])


def training_batch(size: str, batch: int, tiny: bool) -> Any:
    """``inference.bench.synthetic_batch`` with a rendered caption, its labels and every waypoint present."""
    from wild_drive.build.qa import render_caption
    from wild_drive.inference.bench import synthetic_batch
    from wild_drive.vocab import vocabularies

    image, points = TINY_INPUT if tiny else (None, None)
    out = synthetic_batch(size, batch, image=image, points=points)
    labels = {slot: values[1] for slot, values in vocabularies().items()}
    out.caption, out.labels = [render_caption(labels)] * batch, [dict(labels) for _ in range(batch)]
    out.waypoints = torch.cumsum(torch.ones_like(out.waypoints) * torch.tensor([0.0, 1.0]), dim=1)  # straight ahead
    out.waypoint_mask = torch.ones_like(out.waypoint_mask)
    return out


def peak_memory_gib(device: torch.device) -> float:
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**30
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # KiB on Linux


def autocast(device: torch.device):
    return torch.autocast(device.type, dtype=torch.bfloat16)


def time_training(module: Any, batch: Any, steps: int, device: torch.device) -> dict[str, Any]:
    """Steps per second of ``training_step`` + backward + AdamW step under bf16 autocast, after one warm-up step."""
    from wild_drive.inference.timing import _now

    module.train()
    params = [p for group in module.parameter_groups() for p in group["params"]]
    optimiser = torch.optim.AdamW(params, lr=1e-4)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)

    def step() -> float:
        with autocast(device):
            loss = module.training_step(batch, 0)
        loss.backward()
        optimiser.step()
        optimiser.zero_grad(set_to_none=True)
        return float(loss)

    loss = step()
    start = _now(device)
    for _ in range(steps):
        loss = step()
    seconds = _now(device) - start
    return {
        "steps_per_s": steps / seconds,
        "s_per_step": seconds / steps,
        "batch": batch.size,
        "steps": steps,
        "loss": loss,
        "peak_memory_gib": peak_memory_gib(device),
        "precision": "bf16 autocast",
        "trainable_params": sum(p.numel() for p in params),
    }


def time_inference(model: Any, batch: Any, repeats: int) -> dict[str, float]:
    """Median seconds per stage of ``predict`` (batch 1, structured decoding) over ``repeats`` after a warm-up."""
    from wild_drive.inference.timing import STAGES, stage_timer
    from wild_drive.models.llm.structured import StructuredDecoder

    decoder, runs = StructuredDecoder(), []
    with torch.no_grad(), autocast(batch.image.device):
        model.predict(batch, decoder=decoder)
        for _ in range(repeats):
            with stage_timer(model) as seconds:
                model.predict(batch, decoder=decoder)
            runs.append(dict(seconds))
    return {key: statistics.median(run[key] for run in runs) for key in (*STAGES, "total")}


def nf4_unavailable(device: torch.device) -> str | None:
    """Why ``quantize=nf4`` cannot run here, or None."""
    if device.type != "cuda":
        return "nf4 needs CUDA (bitsandbytes' 4-bit kernels)"
    try:
        import bitsandbytes  # noqa: F401
    except Exception as exc:  # not installed, or a build without this GPU's kernels
        return f"bitsandbytes does not import ({type(exc).__name__}: {exc})"
    return None


def check_size(
    size: str, args: argparse.Namespace, weights: Path, cache: Path, device: torch.device, skipped: list[str]
) -> dict[str, Any]:
    from wild_drive.inference.bench import synthetic_batch
    from wild_drive.inference.decoding import quantize_llm
    from wild_drive.training.run import build_phase

    started = time.perf_counter()
    write_stand_ins(weights, cache, size, tiny=args.tiny)
    experiment = {"0_5b": "wild_drive_0_5b", "3b": "wild_drive_3b"}[size]
    overrides = [
        f"paths.weights_dir={weights}",
        f"paths.cache_dir={cache}",
        "paths.data_dir=/nonexistent",
        *(TINY_OVERRIDES if args.tiny else []),
    ]
    cfg = compose_experiment(experiment, overrides)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Lightning's self.log outside a Trainer
        module, _ = build_phase(cfg, 1)
        module = module.to(device)
        train_batch = training_batch(size, args.train_batch or int(cfg.data.batch_size), args.tiny).to(device)
        result: dict[str, Any] = {
            "experiment": experiment,
            "stand_in_s": time.perf_counter() - started,
            "train": time_training(module, train_batch, args.steps, device),
        }
        del train_batch
        model = module.model.eval()
        model.set_routing("hard")
        image, points = TINY_INPUT if args.tiny else (None, None)
        one = synthetic_batch(size, 1, image=image, points=points).to(device)
        result["inference"] = {"bf16": time_inference(model, one, args.repeats)}
        reason = nf4_unavailable(device)
        if reason:
            skipped.append(f"{size} nf4: {reason}")
            print(f"skipped {size} nf4: {reason}", flush=True)
        else:
            quantize_llm(model.llm, "nf4")
            result["inference"]["nf4"] = time_inference(model, one, args.repeats)
    return result


def check_tiny_suite(args: argparse.Namespace, cache: Path, device: torch.device) -> dict[str, Any]:
    """The tiny default's phase-1 step (after its encoder warm-up: the whole model trains) at its batch size."""
    from wild_drive.training.run import build_phase

    cfg = compose_experiment("wild_drive_tiny", [f"paths.cache_dir={cache}", "paths.data_dir=/nonexistent"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        module, _ = build_phase(cfg, 1)
        module.phase1_encoder_epochs = 0  # time the full step, not the warm-up's encoder-only one
        batch = training_batch("tiny", 2 if args.tiny else int(cfg.data.batch_size), args.tiny).to(device)
        return time_training(module.to(device), batch, args.steps, device)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", required=True, help="the JSON file written")
    parser.add_argument("--sizes", nargs="+", default=["0_5b", "3b"], choices=list(SNAPSHOTS))
    parser.add_argument("--steps", type=int, default=5, help="timed training steps (after one warm-up step)")
    parser.add_argument("--repeats", type=int, default=3, help="timed predict calls per stage table (after a warm-up)")
    parser.add_argument("--train-batch", type=int, default=0, help="training batch size (0: the experiment's)")
    parser.add_argument("--weights", default=None, help="folder for the stand-in weights (default: a temporary one)")
    parser.add_argument("--cache", default=None, help="the tokenizer's cache folder (default: a temporary one)")
    parser.add_argument("--tiny", action="store_true", help="toy shapes and inputs: the CPU test of this script")
    args = parser.parse_args()
    if args.tiny:
        args.steps, args.repeats, args.train_batch = min(args.steps, 2), 1, args.train_batch or 2
    from wild_drive.inference.bench import machine_line
    from wild_drive.inference.flops import gemm_rates

    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    print(machine_line(), flush=True)
    with tempfile.TemporaryDirectory() as scratch:
        weights = Path(args.weights or Path(scratch) / "weights")
        cache = Path(args.cache or Path(scratch) / "cache")
        report: dict[str, Any] = {
            "machine": machine_line(),
            "device": str(device),
            "tiny": args.tiny,
            "gemm_tflops": {
                k: v / 1e12
                for k, v in gemm_rates(
                    device, size=256 if args.tiny else 4096, seconds=0.1 if args.tiny else 1.0
                ).items()
            },
            "paper_s_per_sample": PAPER_S_PER_SAMPLE,
            "sizes": {},
            "skipped": [],
        }
        for size in args.sizes:
            report["sizes"][size] = check_size(size, args, weights, cache, device, report["skipped"])
            print(json.dumps({size: report["sizes"][size]}), flush=True)
            if device.type == "cuda":
                torch.cuda.empty_cache()
        report["tiny_suite"] = {"train": check_tiny_suite(args, cache, device)}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
