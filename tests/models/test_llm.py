"""The Qwen2 backbones behind the llm contract: planning token, loss, padding, reload, missing weights."""

from __future__ import annotations

import pytest
import torch

from wild_drive.models.llm import BUILTIN_MODULES
from wild_drive.models.llm.base import LLMBackbone, MissingWeightsError
from wild_drive.models.llm.qwen_models import QWEN2_5_SHAPES, Qwen2_5_0_5B, Qwen2_5_3B, Qwen2Tiny

TINY = dict(hidden_size=64, num_layers=2, num_heads=4, num_kv_heads=2, intermediate_size=128, seed=0)
ANSWERS = ["Weather: sunny, illumination: daylight.", "Suggestion: stop.", "Terrain: gravel, difficulty: hard. Go."]


@pytest.fixture(scope="module")
def cache_dir(pytestconfig):
    return str(pytestconfig.cache.mkdir("wild_drive_qwen_tokenizer"))


@pytest.fixture(scope="module")
def tiny(cache_dir):
    return Qwen2Tiny(cache_dir=cache_dir, **TINY).eval()


def prefix(llm, batch=3, tokens=4, seed=0):
    generator = torch.Generator().manual_seed(seed)
    embeds = torch.randn(batch, tokens, llm.hidden_size, generator=generator)
    mask = torch.ones(batch, tokens, dtype=torch.bool)
    mask[1, 2:] = False  # sample 1 has only two bridge tokens
    return embeds, mask


def reference_plan_state(llm, embeds, mask, answer):
    """Sample alone, built without the splice code: masked bridge tokens are simply left out."""
    tok = llm.tokenizer
    ids_after = llm.prompt_after + tok.encode(answer, add_special_tokens=False) + [llm.end_token_id, llm.plan_token_id]
    parts = [
        llm.embed(torch.tensor(llm.prompt_before)[None])[0],
        embeds[mask],
        llm.embed(torch.tensor(ids_after)[None])[0],
    ]
    sequence = torch.cat(parts)[None]  # (1, L, hidden)
    hidden = llm.causal_lm.model(inputs_embeds=sequence).last_hidden_state
    return hidden[0, -1]


def test_contract_attributes(tiny):
    assert isinstance(tiny, LLMBackbone)
    assert tiny.hidden_size == 64 and tiny.pretrained is False
    assert tiny.tokenizer.convert_tokens_to_ids("<|plan|>") == tiny.plan_token_id == 151665
    assert tiny.plan_token_id < tiny.causal_lm.get_input_embeddings().num_embeddings
    assert "wild_drive.models.llm.qwen_models" in BUILTIN_MODULES
    assert (Qwen2Tiny.registry_name, Qwen2_5_0_5B.registry_name, Qwen2_5_3B.registry_name) == (
        "qwen2_tiny",
        "qwen2_5_0_5b",
        "qwen2_5_3b",
    )


@pytest.mark.parametrize("side", ["left", "right"])
def test_plan_state_is_the_hidden_state_at_the_planning_token(tiny, side):
    embeds, mask = prefix(tiny)
    tiny.padding_side = side
    try:
        with torch.no_grad():
            out = tiny(embeds, mask, ANSWERS)
            expected = torch.stack([reference_plan_state(tiny, embeds[b], mask[b], ANSWERS[b]) for b in range(3)])
    finally:
        tiny.padding_side = "right"
    assert out.plan_state.shape == (3, 64)
    torch.testing.assert_close(out.plan_state, expected, atol=1e-5, rtol=1e-4)
    # The three samples' states differ (different answers), so a wrong row would be caught.
    assert torch.cdist(out.plan_state, out.plan_state).fill_diagonal_(1.0).min() > 1e-3


@pytest.mark.parametrize("head_dtype", ["float32", "bfloat16"])
def test_loss_is_answer_token_cross_entropy(tiny, head_dtype):
    """The cheap loss (the head at answer tokens only, in vocabulary tiles) equals Hugging Face's full-logits
    loss: exactly in float32, to bf16 rounding in bfloat16."""
    from wild_drive.models.llm.splice import build_layout, splice

    embeds, mask = prefix(tiny)
    tiny.head_dtype = head_dtype
    try:
        with torch.no_grad():
            loss = tiny(embeds, mask, ANSWERS).loss
    finally:
        tiny.head_dtype = "auto"
    with torch.no_grad():
        layout = build_layout(
            before=[tiny.prompt_before] * 3,
            after=[tiny.prompt_after] * 3,
            prefix_mask=mask,
            answers=tiny._answer_ids(ANSWERS),
            plan_id=tiny.plan_token_id,
            pad_id=tiny.pad_token_id,
        )
        full = tiny.causal_lm(
            inputs_embeds=splice(tiny.embed(layout.input_ids), embeds, layout.prefix_positions),
            attention_mask=layout.attention_mask,
            position_ids=layout.position_ids,
            labels=layout.labels,
        ).loss
    if head_dtype == "float32":
        torch.testing.assert_close(loss, full)
    else:
        assert abs(float(loss - full)) < 1e-3 * float(full)
    answer_tokens = sum(len(tiny.tokenizer.encode(a)) + 1 for a in ANSWERS)
    assert int((layout.labels != -100).sum()) == answer_tokens  # answer + <|im_end|>, nothing else
    assert abs(float(loss) - torch.log(torch.tensor(151936.0)).item()) < 1.5  # near-uniform at random init


def test_generate_shapes_and_determinism(tiny):
    embeds, mask = prefix(tiny)
    texts, plan_state = tiny.generate(embeds, mask, max_new_tokens=5)
    assert len(texts) == 3 and all(isinstance(t, str) for t in texts)
    assert plan_state.shape == (3, 64) and torch.isfinite(plan_state).all()
    again, state_again = tiny.generate(embeds, mask, max_new_tokens=5, padding_side="right")
    assert again == texts
    torch.testing.assert_close(state_again, plan_state)


def test_bad_inputs_are_named(tiny):
    embeds, mask = prefix(tiny)
    with pytest.raises(ValueError, match="prefix_embeds must be"):
        tiny(embeds[..., :10], mask, ANSWERS)
    with pytest.raises(ValueError, match="prefix_mask"):
        tiny(embeds, mask[:, :2], ANSWERS)
    with pytest.raises(ValueError, match="2 answers"):
        tiny(embeds, mask, ANSWERS[:2])


def test_questions_from_the_benchmark_config(cache_dir):
    from omegaconf import OmegaConf

    from wild_drive.config import config_dir

    questions = OmegaConf.to_container(OmegaConf.load(f"{config_dir()}/benchmark/orc2p.yaml").questions)
    llm = Qwen2Tiny(cache_dir=cache_dir, questions=questions, **TINY)
    prompt = llm.tokenizer.decode(llm.prompt_after)
    assert f"4. {questions['obstacle']}" in prompt and f"5. {questions['suggestion']}" in prompt
    assert prompt.endswith("<|im_start|>assistant\n")
    with pytest.raises(ValueError, match="lacks the tasks"):
        Qwen2Tiny(cache_dir=cache_dir, questions={"weather": "?"}, **TINY)


def test_saved_tiny_reloads_through_the_pretrained_path(tiny, tmp_path, cache_dir):
    tiny.save_pretrained(str(tmp_path))
    reloaded = Qwen2_5_0_5B(weights_dir=str(tmp_path), lora=None, dtype="float32").eval()
    assert reloaded.pretrained is True and reloaded.plan_token_id == tiny.plan_token_id
    embeds, mask = prefix(tiny)
    with torch.no_grad():
        a, b = tiny(embeds, mask, ANSWERS), reloaded(embeds, mask, ANSWERS)
    torch.testing.assert_close(a.loss, b.loss)
    torch.testing.assert_close(a.plan_state, b.plan_state)


def test_missing_weights_name_the_path_and_the_model_id(tmp_path):
    absent = tmp_path / "weights" / "Qwen2.5-3B-Instruct"
    with pytest.raises(MissingWeightsError) as caught:
        Qwen2_5_3B(weights_dir=str(absent), hf_cache_dir=str(tmp_path / "empty_hf_cache"))
    message = str(caught.value)
    assert str(absent) in message and "Qwen/Qwen2.5-3B-Instruct" in message
    assert caught.value.__cause__ is None and caught.value.__suppress_context__


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error on machines without a GPU")
def test_4bit_without_gpu_is_a_clear_error(tiny, tmp_path):
    tiny.save_pretrained(str(tmp_path))
    with pytest.raises(RuntimeError, match="load_in_4bit needs a CUDA GPU"):
        Qwen2_5_0_5B(weights_dir=str(tmp_path), load_in_4bit=True)


def test_random_init_is_flagged(monkeypatch, cache_dir):
    # The real shape needs ~2 GB; the code path is the same with a small one.
    small = dict(
        hidden_size=32,
        intermediate_size=64,
        num_hidden_layers=1,
        num_attention_heads=2,
        num_key_value_heads=1,
        tie_word_embeddings=True,
    )
    monkeypatch.setitem(QWEN2_5_SHAPES, "Qwen/Qwen2.5-0.5B-Instruct", small)
    with pytest.warns(UserWarning, match="RANDOM WEIGHTS"):
        llm = Qwen2_5_0_5B(weights_dir="/nonexistent", init="random", lora=None, cache_dir=cache_dir, seed=0)
    assert llm.pretrained is False and llm.hidden_size == 32
    with pytest.raises(ValueError, match="init must be"):
        Qwen2_5_0_5B(init="randomly")


def test_lora_trains_only_adapters_and_the_plan_embedding(cache_dir):
    lora = {"r": 4, "alpha": 4, "dropout": 0.0, "target_modules": ["q_proj", "v_proj"]}
    llm = Qwen2Tiny(cache_dir=cache_dir, lora=lora, **TINY)
    trainable = {name for name, p in llm.named_parameters() if p.requires_grad}
    assert "plan_embedding" in trainable
    assert all("lora_" in name for name in trainable - {"plan_embedding"})
    assert {n.split(".")[-3] for n in trainable - {"plan_embedding"}} == {"lora_A", "lora_B"}
    assert sum("q_proj" in n for n in trainable) == sum("v_proj" in n for n in trainable) == 2 * TINY["num_layers"]
    assert len(llm.trainable_parameters()) == len(trainable)
    frozen = {n: p.detach().clone() for n, p in llm.named_parameters() if not p.requires_grad}
    optimiser = torch.optim.SGD(llm.trainable_parameters(), lr=1.0)
    embeds, mask = prefix(llm)
    llm(embeds, mask, ANSWERS).loss.backward()
    optimiser.step()
    assert all(torch.equal(p, frozen[n]) for n, p in llm.named_parameters() if n in frozen)
    full = Qwen2Tiny(cache_dir=cache_dir, **TINY)  # lora: null trains everything
    assert len(full.trainable_parameters()) == len(list(full.parameters()))


def test_built_by_name_from_its_config(cache_dir):
    from omegaconf import OmegaConf

    from wild_drive import registry
    from wild_drive.config import config_dir

    cfg = OmegaConf.load(f"{config_dir()}/llm/qwen2_tiny.yaml")
    cfg.cache_dir = cache_dir
    llm = registry.build("llm", cfg)
    assert type(llm) is Qwen2Tiny and llm.hidden_size == cfg.hidden_size and llm.trainable_parameters()
    for name in ("qwen2_5_0_5b", "qwen2_5_3b"):
        pretrained = OmegaConf.to_container(OmegaConf.load(f"{config_dir()}/llm/{name}.yaml"))  # unresolved
        assert pretrained["name"] == name and pretrained["lora"]["r"] == 16 and pretrained["lora"]["alpha"] == 16
        assert pretrained["weights_dir"].endswith(registry.get("llm", name).model_id.split("/")[-1])


def test_head_skip_below_reaches_the_text_loss(tiny, cache_dir):
    """The backbone hands ``head_skip_below`` to the head's loss: above every answer token's loss the bridge tokens
    get no gradient from L_text (the value stays the same), at 0 they get one."""
    embeds, mask = prefix(tiny)
    embeds.requires_grad_()
    try:
        grads = {}
        for skip in (0.0, 1e9):
            tiny.head_skip_below = skip
            loss = tiny(embeds, mask, ANSWERS).loss
            grads[skip] = (float(loss.detach()), torch.autograd.grad(loss, embeds)[0])
    finally:
        tiny.head_skip_below = 0.0
    assert grads[0.0][0] == pytest.approx(grads[1e9][0], rel=1e-6)
    assert float(grads[0.0][1].abs().max()) > 0 and float(grads[1e9][1].abs().max()) == 0.0
    with pytest.raises(ValueError, match="head_skip_below"):
        Qwen2Tiny(cache_dir=cache_dir, **TINY, head_skip_below=-1.0)


def reference_log_likelihood(llm, embeds, mask, text):
    """log p(text | prompt, bridge tokens) of one sample, built without the splice code (fp32 full logits)."""
    ids = llm.tokenizer.encode(text, add_special_tokens=False)
    parts = [
        llm.embed(torch.tensor(llm.prompt_before)[None])[0],
        embeds[mask],
        llm.embed(torch.tensor(llm.prompt_after + ids)[None])[0],
    ]
    hidden = llm.causal_lm.model(inputs_embeds=torch.cat(parts)[None]).last_hidden_state[0]  # (L, hidden)
    log_probs = torch.log_softmax(llm.causal_lm.lm_head(hidden).float(), dim=-1)  # (L, V)
    sources = torch.arange(hidden.shape[0] - len(ids) - 1, hidden.shape[0] - 1)  # the states that predict the text
    return log_probs[sources, torch.tensor(ids)].sum()


def test_text_log_likelihood_scores_each_answer_alone(tiny):
    embeds, mask = prefix(tiny)
    with torch.no_grad():
        scores = tiny.text_log_likelihood(embeds, mask, ANSWERS)  # (3,), padded rows of different lengths
        for i, answer in enumerate(ANSWERS):  # sample 1 has masked bridge tokens
            torch.testing.assert_close(
                scores[i], reference_log_likelihood(tiny, embeds[i], mask[i], answer), rtol=1e-4, atol=1e-4
            )
        # with the closing end-of-turn token: what the text loss averages, for one sample
        closed = tiny.text_log_likelihood(embeds[:1], mask[:1], ANSWERS[:1], end=True)
        tokens = len(tiny.tokenizer.encode(ANSWERS[0], add_special_tokens=False)) + 1
        loss = tiny(embeds[:1], mask[:1], ANSWERS[:1]).loss
    assert closed[0] < scores[0]  # one more token, of probability below 1
    torch.testing.assert_close(-closed[0] / tokens, loss.float(), rtol=2e-2, atol=2e-2)  # the loss's head may be bf16
    with pytest.raises(ValueError, match="empty text"):
        tiny.text_log_likelihood(embeds[:1], mask[:1], [""])


def test_text_log_likelihood_given_text_is_read_and_not_scored(tiny):
    embeds, mask = prefix(tiny)
    given, texts = (
        "Weather: sunny,",
        [" illumination: daylight.", " illumination: darkness.", " illumination: twilight."],
    )
    with torch.no_grad():
        scores = tiny.text_log_likelihood(embeds, mask, texts, given=given)  # (3,)
        whole = tiny.text_log_likelihood(embeds, mask, [given + t for t in texts])
        alone = tiny.text_log_likelihood(embeds, mask, [given] * 3)
        per_row = tiny.text_log_likelihood(embeds, mask, texts, given=[given, "", given])
    torch.testing.assert_close(
        scores, whole - alone, rtol=1e-4, atol=1e-4
    )  # log p(given, text) = log p(given) + log p(text | given)
    torch.testing.assert_close(per_row[[0, 2]], scores[[0, 2]], rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(
        per_row[1], tiny.text_log_likelihood(embeds[1:2], mask[1:2], texts[1:2])[0], rtol=1e-4, atol=1e-4
    )
    assert not torch.allclose(per_row[1], scores[1])  # the given text changes what follows
    with pytest.raises(ValueError, match="2 given texts for 3"):
        tiny.text_log_likelihood(embeds, mask, texts, given=[given, given])
