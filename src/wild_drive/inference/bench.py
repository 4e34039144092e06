"""The runtime benchmark (``python -m wild_drive.bench``): seconds per sample by stage, for every decoding variant.

Models are the experiments' components with random weights (``init=random``: nothing is downloaded), so the figures
are the architecture's cost, not a trained model's. Two tables:

* **LLM stage** (bridge tokens in, caption and planning state out) per size, dtype and variant: Hugging Face
  ``generate`` of a full-length answer (greedy, as many tokens as a caption has), our greedy loop, structured decoding,
  and temporal speculative decoding with a draft the model accepts whole (``speculative_hit``) or rejects at its first
  slot (``speculative_miss``): the two ends between which the acceptance rate places it. Batch 1 for all, then
  the fastest structured variant at larger batches (throughput).
* **Whole pipeline** at batch 1 on a native-size image and a full LiDAR sweep (synthetic), by stage, for HF
  ``generate`` and the fastest variant.

The bound (``inference/flops.py``): the machine's GEMM rate, measured at the start of the run (fp32, bf16 where the
hardware has it, int8 on the CPU), and every row's FLOPs counted from the shapes (once per variant and batch, on its
first row), so each stage prints its GFLOP, its seconds and the fraction of its dtype's GEMM rate it reached.

Every variant of a size runs in the same process on the same model, so their ratios are fair; what did not fit the
time budget is listed as skipped. ``prompt_layouts=[paper,text_first]`` builds each size once per ``llm.prompt_layout``
(the same seed) and runs every row for each.
"""

from __future__ import annotations

import contextlib
import logging
import platform
import statistics
import time
import warnings
from typing import Any

import torch

from wild_drive.inference.flops import bound_dtype, bound_fraction, count_flops, flop_counter, gemm_rates
from wild_drive.inference.timing import STAGES, stage_meter, stage_timer

log = logging.getLogger(__name__)

# size -> (experiment, image (H, W), LiDAR points of a sweep, the LLM's weight dtype)
SIZES: dict[str, tuple[str, tuple[int, int], int, str]] = {
    "tiny": ("wild_drive_tiny", (150, 250), 30000, "float32"),
    "0_5b": ("wild_drive_0_5b", (720, 1280), 120000, "float32"),
    "3b": ("wild_drive_3b", (720, 1280), 120000, "bfloat16"),  # 12 GiB in float32: more than a small box spares
}
LLM_VARIANTS = ("hf_generate", "greedy", "structured", "speculative_hit", "speculative_miss")


def build_model(size: str, *, cache_dir: str, prompt_layout: str | None = None) -> Any:
    """The ``size``'s experiment components with random weights (the LLM in its ``SIZES`` dtype), in eval mode;
    ``prompt_layout`` replaces the experiment's ``llm.prompt_layout`` (same seed, so the same weights)."""
    from hydra import compose, initialize_config_dir

    from wild_drive.config import config_dir
    from wild_drive.training.model import WildDrive
    from wild_drive.training.run import component_config

    experiment = SIZES[size][0]
    overrides = [f"+experiment={experiment}", f"paths.cache_dir={cache_dir}", "paths.data_dir=/nonexistent"]
    if prompt_layout is not None:
        overrides.append(f"llm.prompt_layout={prompt_layout}")
    if size != "tiny":
        overrides += ["camera_encoder.init=random", "llm.init=random", "llm.lora=null", f"llm.dtype={SIZES[size][3]}"]
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():  # inside ``python -m wild_drive.bench``: the same config tree
        cfg = compose("train", overrides=overrides)
    else:
        with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
            cfg = compose("train", overrides=overrides)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the RANDOM WEIGHTS warning: wanted here
        torch.manual_seed(0)
        model = WildDrive(**component_config(cfg)).eval()
    model.set_routing("hard")  # inference routing (phase 2)
    return model


def synthetic_batch(size: str, batch: int, *, image: tuple[int, int] | None = None, points: int | None = None) -> Any:
    """A batch of the size's native image and a full sweep of points on a ground plane with clutter (random);
    ``image`` (H, W) and ``points`` replace the size's own."""
    from wild_drive.batch import HORIZONS_S, Batch

    (height, width), count = image or SIZES[size][1], points or SIZES[size][2]
    generator = torch.Generator().manual_seed(0)
    xy = torch.rand(batch, count, 2, generator=generator) * torch.tensor([60.0, 45.0]) - torch.tensor([30.0, 13.0])
    z = -1.7 + torch.rand(batch, count, 1, generator=generator) ** 4 * 2.5
    points = torch.cat((xy, z, torch.rand(batch, count, 1, generator=generator)), dim=-1)  # (B, N, 4)
    focal = 0.8 * width
    cam_K = torch.tensor([[focal, 0, width / 2], [0, focal, height / 2], [0, 0, 1.0]])
    cam_RT = torch.tensor(
        [[1.0, 0, 0, 0], [0, 0, -1, 0.2], [0, 1, 0, 0.3], [0, 0, 0, 1]]
    )  # X right, Y fwd, Z up -> cam
    steps = len(HORIZONS_S)
    return Batch(
        image=torch.rand(batch, 3, height, width, generator=generator),
        points=points,
        points_mask=torch.ones(batch, count, dtype=torch.bool),
        cam_K=cam_K.expand(batch, 3, 3).clone(),
        cam_RT=cam_RT.expand(batch, 4, 4).clone(),
        camera_present=torch.ones(batch, dtype=torch.bool),
        lidar_present=torch.ones(batch, dtype=torch.bool),
        waypoints=torch.zeros(batch, steps, 2),
        waypoint_mask=torch.zeros(batch, steps, dtype=torch.bool),
        velocity=torch.zeros(batch, 2),
        action=torch.zeros(batch, dtype=torch.long),
        caption=[""] * batch,
        labels=[{}] * batch,
        sequence=[f"bench{i}" for i in range(batch)],
        timestamp=[1000] * batch,
        weather=[""] * batch,
        illumination=[""] * batch,
    )


def answer_length(llm: Any) -> int:
    """Tokens of a typical caption and its end-of-turn token (what a full greedy answer writes)."""
    from wild_drive.build.qa import render_caption
    from wild_drive.vocab import vocabularies

    labels = {slot: values[1] for slot, values in vocabularies().items()}
    return len(llm.tokenizer.encode(render_caption(labels), add_special_tokens=False)) + 1


class HFGenerate:
    """Hugging Face ``generate`` (greedy, KV cache) of exactly ``tokens`` answer tokens from the spliced prompt, then
    ``<|plan|>`` on its cache: the baseline the structured decoders are measured against."""

    name = "hf_generate"

    def __init__(self, tokens: int) -> None:
        self.tokens = tokens

    def __call__(self, llm: Any, prefix_embeds: torch.Tensor, prefix_mask: torch.Tensor, batch: Any = None):
        from wild_drive.models.llm.splice import build_layout, splice

        size, device = prefix_embeds.shape[0], prefix_embeds.device
        layout = build_layout(
            before=[llm.prompt_before] * size,
            after=[llm.prompt_after] * size,
            prefix_mask=prefix_mask,
            pad_id=llm.pad_token_id,
            padding_side="left",
        )
        embeds = splice(llm.embed(layout.input_ids.to(device)), prefix_embeds, layout.prefix_positions)
        mask = layout.attention_mask.to(device).long()
        out = llm.causal_lm.generate(
            inputs_embeds=embeds,
            attention_mask=mask,
            max_new_tokens=self.tokens,
            min_new_tokens=self.tokens,
            do_sample=False,
            num_beams=1,
            pad_token_id=llm.pad_token_id,
            return_dict_in_generate=True,
            use_cache=True,
        )
        answer = out.sequences[:, -self.tokens :]  # (B, T) generated rows of the head
        answer = llm.vocab_ids(answer)  # (B, T) Qwen2.5 ids (the same unless llm.vocab=trimmed)
        full_mask = torch.cat((mask, torch.ones_like(answer)), dim=1)
        plan = torch.full((size, 1), llm.plan_token_id, device=device)
        full_mask = torch.cat((full_mask, torch.ones_like(plan)), dim=1)
        positions = full_mask.cumsum(-1)[:, -1:] - 1
        hidden = llm._decode(llm.embed(plan), full_mask.bool(), positions, out.past_key_values).last_hidden_state[:, -1]
        return llm.tokenizer.batch_decode(answer, skip_special_tokens=True), hidden


class Drafted:
    """Speculative decoding with a fixed draft per row: the model's own answer (``hit``: all accepted) or that
    answer with its first slot changed (``miss``: rejected at once)."""

    def __init__(self, answers: list[dict[str, str]], miss: bool) -> None:
        from wild_drive.models.llm.structured import StructuredDecoder
        from wild_drive.vocab import vocabularies

        self.decoder = StructuredDecoder()
        first = next(iter(vocabularies()))
        other = lambda v: next(x for x in vocabularies()[first] if x != v)  # noqa: E731
        self.drafts = [{**a, first: other(a[first])} if miss else a for a in answers]
        self.name = "speculative_miss" if miss else "speculative_hit"

    def __call__(self, llm: Any, prefix_embeds: torch.Tensor, prefix_mask: torch.Tensor, batch: Any = None):
        out = self.decoder.decode(llm, prefix_embeds, prefix_mask, drafts=self.drafts[: prefix_embeds.shape[0]])
        self.accepted = out.accepted_slots
        return out.texts, out.plan_state


def timed(fn, repeats: int) -> tuple[float, Any]:
    """Median seconds of ``fn()`` over ``repeats`` after one warm-up call, and the last result."""
    result = fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def precision(dtype: str):
    if dtype == "bf16":
        return (
            torch.autocast("cpu", dtype=torch.bfloat16)
            if not torch.cuda.is_available()
            else torch.autocast("cuda", dtype=torch.bfloat16)
        )
    return contextlib.nullcontext()


def decoders(llm: Any, bridged: Any, names: tuple[str, ...]) -> dict[str, Any]:
    from wild_drive.models.llm.structured import StructuredDecoder

    out: dict[str, Any] = {}
    for name in names:
        if name == "hf_generate":
            out[name] = HFGenerate(answer_length(llm))
        elif name == "greedy":
            out[name] = lambda llm_, tokens, mask, batch=None: llm_.generate(
                tokens, mask, max_new_tokens=answer_length(llm_)
            )
        elif name == "structured":
            out[name] = StructuredDecoder()
        else:
            answers = StructuredDecoder().decode(llm, bridged.tokens, bridged.mask).labels
            out[name] = Drafted(answers, miss=name.endswith("miss"))
    return out


def machine_line() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            cpu = next((line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")), cpu)
    except OSError:
        pass
    gpu = f", GPU {torch.cuda.get_device_name()}" if torch.cuda.is_available() else ""
    return (
        f"machine: {cpu}{gpu}; torch {torch.__version__}, {torch.get_num_threads()} threads, "
        f"CPU capability {torch.backends.cpu.get_cpu_capability()}"
    )


def print_stage_bounds(row: dict[str, Any], rates: dict[str, float]) -> None:
    """One line per stage of a pipeline row: GFLOP, seconds, the bound's dtype and rate, the fraction reached."""
    for stage in (*STAGES, "total"):
        dtype = row["bound_dtype"][stage]
        rate = rates.get(dtype, rates["fp32"])
        print(
            f"    {stage:15s} {row['gflop'][stage]:10.3f} GFLOP {row[stage]:9.4f} s  bound {dtype} "
            f"{rate / 1e12:.3f} TFLOP/s  reached {row['bound'][stage]:7.1%}"
        )


def pipeline_bounds(
    flops: dict[str, float], seconds: dict[str, float], rates: dict[str, float], dtype: str, quant: str
) -> dict[str, Any]:
    """A pipeline row's ``gflop``, ``bound_dtype`` and ``bound`` (fraction) entries, per stage and total."""
    dtypes = {stage: bound_dtype(dtype, quant, stage) for stage in STAGES}
    dtypes["total"] = dtype if quant == "none" else "fp32"
    return {
        "gflop": {k: v / 1e9 for k, v in flops.items()},
        "bound_dtype": dtypes,
        "bound": {k: bound_fraction(flops[k], seconds[k], rates, dtypes[k]) for k in flops},
    }


def run_bench(cfg) -> list[dict[str, Any]]:
    """Print the tables; return their rows (also written as JSON lines to ``cfg.output_file`` when set)."""
    from wild_drive.inference.decoding import quantize_llm

    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    device = torch.device(cfg.device if cfg.get("device") else ("cuda" if torch.cuda.is_available() else "cpu"))
    print(machine_line())
    print(f"device {device}; times: median of {cfg.repeats} calls after a warm-up, seconds per sample")
    rates = gemm_rates(device, size=int(cfg.gemm_size), seconds=float(cfg.gemm_seconds))
    print(
        f"GEMM bound ({cfg.gemm_size}^3 products, this run): "
        + ", ".join(f"{dtype} {rate / 1e12:.3f} TFLOP/s" for dtype, rate in rates.items())
        + ("" if "bf16" in rates else " (no bf16 hardware: bf16 rows are bounded by fp32's rate)")
    )
    rows: list[dict[str, Any]] = []
    skipped: list[str] = []
    flops_of: dict[tuple[Any, ...], Any] = {}  # (size, layout, table, variant, batch) -> FLOPs: on the first row

    def emit(row: dict[str, Any]) -> None:
        rows.append(row)
        print(
            " | ".join(
                f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                for k, v in row.items()
                if not isinstance(v, dict)
            ),
            flush=True,
        )

    def counted(key: tuple[Any, ...], fn) -> Any:
        if key not in flops_of:
            flops_of[key] = count_flops(fn)[0]
        return flops_of[key]

    layouts = list(cfg.get("prompt_layouts") or [None])  # None: the experiment's own
    for size, layout in [(size, layout) for size in cfg.sizes for layout in layouts]:
        started = time.perf_counter()
        model = build_model(size, cache_dir=str(cfg.cache_dir), prompt_layout=layout).to(device)
        llm = model.llm
        layout = llm.prompt_layout
        print(
            f"\n== {size} ({SIZES[size][0]}, prompt layout {layout}, random weights): "
            f"{sum(p.numel() for p in model.parameters()):,} params, "
            f"image {SIZES[size][1]}, {SIZES[size][2]} points; built in {time.perf_counter() - started:.1f} s"
        )
        one = synthetic_batch(size, 1).to(device)
        with torch.no_grad():
            bridged = model.bridge(model.encode(one))
        print(
            f"bridge tokens {bridged.tokens.shape[1]}, prompt {len(llm.prompt_before)} + {len(llm.prompt_after)} "
            f"tokens, answer {answer_length(llm)} tokens"
        )
        over = lambda: time.perf_counter() - started > float(cfg.budget_s)  # noqa: E731
        for quant in cfg.quantize:
            if quant != "none":
                if (quant == "int8") == (device.type == "cuda") or (quant == "int8" and SIZES[size][3] != "float32"):
                    skipped.append(f"{size} {quant} ({device.type}, LLM weights {SIZES[size][3]})")
                    continue
                quantize_llm(llm, quant)
            dtypes = cfg.dtypes if SIZES[size][3] == "float32" else ["bf16"]  # bf16 weights: bf16 it is
            for dtype in dtypes if quant == "none" else ["fp32" if quant == "int8" else "bf16"]:
                baseline = None
                with torch.no_grad(), precision(dtype):
                    for name, decoder in decoders(llm, bridged, tuple(cfg.variants)).items():
                        if over():
                            skipped.append(f"{size} {quant} {dtype} {name} (budget)")
                            continue
                        call = lambda: decoder(llm, bridged.tokens, bridged.mask, one)  # noqa: E731
                        seconds, _ = timed(call, int(cfg.repeats))
                        flops = counted((size, layout, "llm", name, 1), call)
                        baseline = seconds if name == "hf_generate" else baseline
                        emit(
                            {
                                "table": "llm",
                                "size": size,
                                "prompt_layout": layout,
                                "quantize": quant,
                                "dtype": dtype,
                                "variant": name,
                                "batch": 1,
                                "s_per_sample": seconds,
                                "speedup_vs_hf": baseline / seconds if baseline else float("nan"),
                                "gflop": flops / 1e9,
                                "bound": bound_fraction(flops, seconds, rates, bound_dtype(dtype, quant, "llm")),
                            }
                        )
                    for batch_size in cfg.batch_sizes:
                        if batch_size == 1:
                            continue
                        if over():
                            skipped.append(f"{size} {quant} {dtype} structured batch {batch_size} (budget)")
                            continue
                        from wild_drive.models.llm.structured import StructuredDecoder

                        tokens = bridged.tokens.expand(batch_size, -1, -1).contiguous()
                        mask = bridged.mask.expand(batch_size, -1).contiguous()
                        call = lambda: StructuredDecoder()(llm, tokens, mask)  # noqa: E731
                        seconds, _ = timed(call, int(cfg.repeats))
                        flops = counted((size, layout, "llm", "structured", batch_size), call)
                        emit(
                            {
                                "table": "llm",
                                "size": size,
                                "prompt_layout": layout,
                                "quantize": quant,
                                "dtype": dtype,
                                "variant": "structured",
                                "batch": batch_size,
                                "s_per_sample": seconds / batch_size,
                                "samples_per_s": batch_size / seconds,
                                "gflop": flops / batch_size / 1e9,
                                "bound": bound_fraction(flops, seconds, rates, bound_dtype(dtype, quant, "llm")),
                            }
                        )
                    for name, decoder in decoders(llm, bridged, tuple(cfg.pipeline_variants)).items():
                        if over():
                            skipped.append(f"{size} {quant} {dtype} pipeline {name} (budget)")
                            continue
                        stages: dict[str, list[float]] = {}
                        model.predict(one, decoder=decoder)  # warm-up
                        for _ in range(int(cfg.repeats)):
                            with stage_timer(model) as secs:
                                model.predict(one, decoder=decoder)
                            for key, value in secs.items():
                                stages.setdefault(key, []).append(value)
                        seconds = {k: statistics.median(stages[k]) for k in (*STAGES, "total")}
                        key = (size, layout, "pipeline", name, 1)
                        if key not in flops_of:
                            with (
                                torch.no_grad(),
                                flop_counter() as counter,
                                stage_meter(model, counter.get_total_flops) as flops,
                            ):
                                model.predict(one, decoder=decoder)
                            flops_of[key] = dict(flops)
                        row = {
                            "table": "pipeline",
                            "size": size,
                            "prompt_layout": layout,
                            "quantize": quant,
                            "dtype": dtype,
                            "variant": name,
                            **seconds,
                            **pipeline_bounds(flops_of[key], seconds, rates, dtype, quant),
                        }
                        emit(row)
                        print_stage_bounds(row, rates)
        model = llm = bridged = None  # free them before the next size (the closures above ran already)
    if skipped:
        print("skipped: " + "; ".join(skipped))
    if cfg.get("output_file"):
        import json
        from pathlib import Path

        Path(cfg.output_file).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.output_file).write_text("".join(json.dumps(r) + "\n" for r in rows))
    return rows
