"""Load-time switches of a trained model: ``decoding=greedy|structured|speculative``, ``quantize=none|int8|nf4``.

``greedy`` is the LLM's own ``generate`` (free text, what training's evaluation used); ``structured`` forces the
caption template and decodes only slot values (:mod:`wild_drive.models.llm.structured`); ``speculative`` adds the
previous frame's answer as a draft (:mod:`wild_drive.models.llm.speculative`). ``int8`` is PyTorch's dynamic int8
quantisation of the LLM's linear layers (CPU kernels); ``nf4`` is bitsandbytes' 4-bit NF4 (CUDA only).
"""

from __future__ import annotations

from typing import Any

DECODINGS = ("greedy", "structured", "speculative")
QUANTIZATIONS = ("none", "int8", "nf4")


def build_decoder(name: str) -> Any:
    """The decoder ``WildDrive.predict(..., decoder=)`` takes; None for ``greedy`` (the LLM's ``generate``)."""
    if name not in DECODINGS:
        raise ValueError(f"decoding={name!r}: one of {list(DECODINGS)}")
    if name == "greedy":
        return None
    if name == "structured":
        from wild_drive.models.llm.structured import StructuredDecoder

        return StructuredDecoder()
    from wild_drive.models.llm.speculative import TemporalSpeculativeDecoder

    return TemporalSpeculativeDecoder()


def quantize_llm(llm: Any, name: str) -> Any:
    """Quantise ``llm``'s linear layers in place (inference only: its text loss no longer runs); returns ``llm``."""
    if name not in QUANTIZATIONS:
        raise ValueError(f"quantize={name!r}: one of {list(QUANTIZATIONS)}")
    if name == "none" or llm is None:
        return llm
    import torch

    causal_lm = llm.causal_lm
    weight = causal_lm.get_input_embeddings().weight
    if name == "int8":
        if weight.device.type != "cpu" or weight.dtype != torch.float32:
            raise ValueError(
                f"quantize=int8 is PyTorch's dynamic int8 on the CPU: the LLM is {weight.dtype} on "
                f"{weight.device} (load it as float32 on the CPU)"
            )
        from torch.ao.quantization import quantize_dynamic

        quantize_dynamic(causal_lm, {torch.nn.Linear}, dtype=torch.qint8, inplace=True)
        return llm
    return _nf4(llm, weight.device)


def _nf4(llm: Any, device: Any) -> Any:
    import torch

    if not torch.cuda.is_available() or device.type != "cuda":
        raise RuntimeError(
            "quantize=nf4 runs bitsandbytes' 4-bit kernels, which need CUDA: "
            f"{'no CUDA device is visible' if not torch.cuda.is_available() else f'the LLM is on {device}'}"
            " (on the CPU use quantize=int8)"
        )
    try:
        import bitsandbytes as bnb
    except ImportError as err:
        raise RuntimeError("quantize=nf4 needs the 'bitsandbytes' package (pip install bitsandbytes)") from err
    for module in list(llm.causal_lm.model.modules()):  # the decoder layers; the head stays as it is
        for child_name, child in list(module.named_children()):
            if isinstance(child, torch.nn.Linear):
                quantized = bnb.nn.Linear4bit(
                    child.in_features,
                    child.out_features,
                    bias=child.bias is not None,
                    compute_dtype=torch.bfloat16,
                    quant_type="nf4",
                )
                quantized.weight = bnb.nn.Params4bit(child.weight.data.cpu(), requires_grad=False, quant_type="nf4")
                if child.bias is not None:
                    quantized.bias = torch.nn.Parameter(child.bias.data, requires_grad=False)
                setattr(module, child_name, quantized.to(device))
    return llm
