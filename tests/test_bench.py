"""``python -m wild_drive.bench`` at the tiny size only (the paper sizes are the benchmark's, not CI's)."""

from __future__ import annotations

import pytest

from wild_drive.inference.timing import STAGES


@pytest.mark.slow  # ~20 s: the tiny model's build and a few decodes
def test_bench_prints_llm_and_pipeline_rows_at_the_tiny_size(pytestconfig, one_thread, capsys):
    from hydra import compose, initialize_config_dir

    from wild_drive.config import config_dir
    from wild_drive.inference.bench import run_bench

    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        cfg = compose(
            "bench",
            overrides=[
                "sizes=[tiny]",
                "prompt_layouts=[text_first]",  # the option reaches the model (the default is the experiment's, paper)
                "variants=[structured,speculative_hit]",
                "pipeline_variants=[structured]",
                "quantize=[none]",
                "dtypes=[fp32]",
                "batch_sizes=[1,2]",
                "repeats=1",
                "device=cpu",
                "output_file=null",
                "gemm_size=256",
                "gemm_seconds=0.1",
                f"cache_dir={pytestconfig.cache.mkdir('wild_drive_qwen_tokenizer')}",
            ],
        )
    rows = run_bench(cfg)
    llm = {(r["variant"], r["batch"]): r for r in rows if r["table"] == "llm"}
    assert {r["prompt_layout"] for r in rows} == {"text_first"}
    assert set(llm) == {("structured", 1), ("speculative_hit", 1), ("structured", 2)}
    assert llm[("structured", 2)]["samples_per_s"] > 0
    (pipeline,) = [r for r in rows if r["table"] == "pipeline"]
    assert all(pipeline[stage] >= 0 for stage in STAGES) and pipeline["total"] > 0
    flops = pipeline["gflop"]
    assert all(flops[stage] > 0 for stage in ("camera_encoder", "lidar_encoder", "bridge", "llm_prefill", "llm_decode"))
    assert sum(flops[stage] for stage in STAGES) <= flops["total"] * (1 + 1e-9)  # the stages lie inside the call
    assert all(pipeline["bound"][stage] > 0 for stage in ("camera_encoder", "llm_prefill", "total"))
    assert all(r["gflop"] > 0 and r["bound"] > 0 for r in llm.values())
    out = capsys.readouterr().out
    assert "machine:" in out and "GEMM bound" in out and "reached" in out
    assert "prompt layout text_first" in out
