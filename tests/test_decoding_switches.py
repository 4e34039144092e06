"""Load-time switches of a trained model (``inference/decoding.py``): the decoder by name, int8 / nf4 quantisation."""

from __future__ import annotations

import pytest
import torch

from wild_drive.inference.decoding import build_decoder, quantize_llm


@pytest.fixture(scope="module")
def llm(pytestconfig):
    """One tiny LLM for the module; the int8 test, last, quantises it."""
    from wild_drive.models.llm.qwen_models import Qwen2Tiny

    return Qwen2Tiny(
        cache_dir=str(pytestconfig.cache.mkdir("wild_drive_qwen_tokenizer")),
        hidden_size=64,
        num_layers=2,
        num_heads=4,
        num_kv_heads=2,
        intermediate_size=128,
        seed=0,
    ).eval()


def test_decoders_by_name():
    assert build_decoder("greedy") is None
    assert build_decoder("structured").name == "structured"
    assert build_decoder("speculative").name == "speculative"
    with pytest.raises(ValueError, match="structured"):
        build_decoder("beam")


def test_the_benchmark_s_hf_generate_writes_what_our_greedy_loop_writes(llm, one_thread):
    from wild_drive.inference.bench import HFGenerate

    torch.manual_seed(3)
    prefix, mask = torch.randn(2, 3, llm.hidden_size), torch.tensor([[1, 1, 1], [0, 1, 1]], dtype=torch.bool)
    ours, _ = llm.generate(prefix, mask, max_new_tokens=6)
    theirs, plan_state = HFGenerate(6)(llm, prefix, mask)
    assert theirs == ours and plan_state.shape == (2, llm.hidden_size)


def test_hf_generate_of_a_trimmed_vocabulary_writes_qwen_ids_as_our_greedy_loop_does(tiny_qwen, one_thread):
    """HF's generate works in the trimmed model's rows; the benchmark maps them back to Qwen2.5 ids."""
    from wild_drive.inference.bench import HFGenerate

    llm = tiny_qwen(vocab="trimmed").eval()
    torch.manual_seed(3)
    prefix, mask = torch.randn(2, 3, llm.hidden_size), torch.tensor([[1, 1, 1], [0, 1, 1]], dtype=torch.bool)
    ours, _ = llm.generate(prefix, mask, max_new_tokens=6)
    theirs, _ = HFGenerate(6)(llm, prefix, mask)
    assert theirs == ours and all(ours)


@pytest.mark.skipif(torch.cuda.is_available(), reason="the CPU's error")
def test_nf4_without_cuda_says_so(llm):
    with pytest.raises(RuntimeError, match="CUDA"):
        quantize_llm(llm, "nf4")


def test_an_unknown_quantisation_is_named(llm):
    with pytest.raises(ValueError, match="int8"):
        quantize_llm(llm, "int4")


def test_int8_quantises_every_linear_layer_and_keeps_the_hidden_states_close(llm, one_thread):
    from torch.ao.nn.quantized.dynamic import Linear as DynamicQuantizedLinear

    from wild_drive.models.llm.structured import StructuredDecoder

    torch.manual_seed(0)
    prefix, mask = torch.randn(2, 3, llm.hidden_size), torch.ones(2, 3, dtype=torch.bool)
    before = llm(prefix, mask, ["Suggestion: stop."] * 2).plan_state
    quantize_llm(llm, "int8")
    linears = [m for m in llm.causal_lm.modules() if isinstance(m, torch.nn.Linear)]
    assert not [m for m in linears if not isinstance(m, DynamicQuantizedLinear)]
    with torch.no_grad():
        hidden, layout, _ = llm._teacher_forced(
            prefix, mask, [llm.tokenizer.encode("Suggestion: stop.")] * 2, plan=True
        )
    after = hidden[torch.arange(2), layout.plan_index]
    assert torch.nn.functional.cosine_similarity(before, after, dim=-1).min() > 0.99
    texts, _ = StructuredDecoder()(llm, prefix, mask)  # the quantised head's rows are dequantised for the decisions
    assert all(text.startswith("Weather: ") for text in texts)
