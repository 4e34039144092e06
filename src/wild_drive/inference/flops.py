"""The bound ``python -m wild_drive.bench`` prints: FLOPs counted from the shapes, and the machine's GEMM rate.

FLOPs are ``torch.utils.flop_counter.FlopCounterMode``'s count (2 per multiply-add of every matmul, convolution and
attention product; element-wise work is not counted), extended to two ops it does not know that the models run
here: the CPU's fused attention kernel and PyTorch's dynamic int8 linear (``quantize=int8``). bitsandbytes' nf4
matmuls are not counted. The rate is the best FLOP/s of an ``n x n`` by ``n x n`` product in the stage's dtype, timed
in the same process on the same threads: a stage reaching it would be as fast as this machine's GEMM.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from typing import Any

import torch
from torch.utils.flop_counter import FlopCounterMode, sdpa_flop_count

from wild_drive.models.precision import bf16_is_fast


def _cpu_attention_flops(query_shape, key_shape, value_shape, *_: Any, **__: Any) -> int:
    return sdpa_flop_count(query_shape, key_shape, value_shape)


def _int8_linear_flops(input_shape, packed_weight, *_: Any, **__: Any) -> int:
    out_features, in_features = packed_weight.unpack()[0].shape  # the int8 weight (out, in)
    return 2 * math.prod(input_shape[:-1]) * out_features * in_features


def _extra_formulas() -> dict[Any, Callable[..., int]]:
    extra: dict[Any, Callable[..., int]] = {
        torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: _cpu_attention_flops
    }
    if hasattr(torch.ops, "quantized") and hasattr(torch.ops.quantized, "linear_dynamic"):
        extra[torch.ops.quantized.linear_dynamic] = _int8_linear_flops
    return extra


def flop_counter() -> FlopCounterMode:
    """A silent ``FlopCounterMode`` with the CPU attention and int8 linear formulas; read ``get_total_flops()``."""
    return FlopCounterMode(display=False, custom_mapping=_extra_formulas())


def count_flops(fn: Callable[[], Any]) -> tuple[int, Any]:
    """FLOPs of ``fn()`` and its result."""
    with flop_counter() as counter:
        result = fn()
    return counter.get_total_flops(), result


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _product(dtype: str, size: int, device: torch.device) -> Callable[[], Any]:
    """A function computing one ``size`` cubed product in ``dtype`` (int8: a dynamic int8 ``nn.Linear``)."""
    generator = torch.Generator(device=device).manual_seed(0)
    a = torch.randn(size, size, generator=generator, device=device)
    if dtype == "int8":
        from torch.ao.quantization import quantize_dynamic

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch.ao's deprecation notices
            linear = quantize_dynamic(
                torch.nn.Sequential(torch.nn.Linear(size, size, bias=False)), {torch.nn.Linear}, dtype=torch.qint8
            )
        return lambda: linear(a)
    b = torch.randn(size, size, generator=generator, device=device)
    if dtype == "bf16":
        a, b = a.bfloat16(), b.bfloat16()
    return lambda: a @ b


def gemm_rate(dtype: str, device: torch.device, *, size: int = 2048, seconds: float = 1.0) -> float:
    """Best FLOP/s of a ``size`` x ``size`` x ``size`` product in ``dtype`` (``fp32``, ``bf16``, ``int8``) over
    about ``seconds`` (at least three calls after a warm-up)."""
    product = _product(dtype, size, device)
    product()
    _sync(device)
    best, calls, started = 0.0, 0, time.perf_counter()
    while calls < 3 or time.perf_counter() - started < seconds:
        start = time.perf_counter()
        product()
        _sync(device)
        best = max(best, 2 * size**3 / (time.perf_counter() - start))
        calls += 1
    return best


def gemm_rates(device: torch.device, *, size: int = 2048, seconds: float = 1.0) -> dict[str, float]:
    """FLOP/s per dtype: fp32 always, bf16 where the hardware has it (:func:`bf16_is_fast`), int8 on the CPU."""
    dtypes = ["fp32"] + (["bf16"] if bf16_is_fast(device) else []) + (["int8"] if device.type == "cpu" else [])
    return {dtype: gemm_rate(dtype, device, size=size, seconds=seconds) for dtype in dtypes}


def bound_dtype(dtype: str, quantize: str, stage: str) -> str:
    """The dtype whose GEMM rate bounds ``stage`` of a row run in ``dtype`` with ``quantize``: int8 rows run the LLM's
    linears in int8 and everything else in float32."""
    if quantize == "int8":
        return "int8" if stage.startswith("llm") else "fp32"
    return dtype


def bound_fraction(flops: float, seconds: float, rates: dict[str, float], dtype: str) -> float:
    """``flops / seconds`` over the rate of ``dtype`` (fp32's where ``dtype`` was not measured); nan for no time."""
    rate = rates.get(dtype, rates["fp32"])
    return flops / seconds / rate if seconds > 0 else float("nan")
