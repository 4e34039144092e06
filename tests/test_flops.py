"""The bench's bound (``inference/flops.py``): FLOPs counted from the shapes equal a hand count; stages get theirs."""

from __future__ import annotations

import warnings

import pytest
import torch
from torch import nn

from wild_drive.inference.flops import bound_dtype, bound_fraction, count_flops, flop_counter, gemm_rate
from wild_drive.inference.timing import stage_meter


def test_a_linear_layer_counts_two_flops_per_multiply_add():
    linear = nn.Linear(8, 16)
    flops, _ = count_flops(lambda: linear(torch.randn(4, 8)))
    assert flops == 2 * 4 * 8 * 16  # rows x in x out multiply-adds (the bias's adds are not counted)


def test_a_strided_conv2d_counts_its_output_sites_times_its_kernel():
    conv = nn.Conv2d(3, 5, 3, stride=2, padding=1)
    flops, out = count_flops(lambda: conv(torch.randn(2, 3, 7, 9)))
    assert out.shape == (2, 5, 4, 5)  # (7 + 2 - 3) // 2 + 1 = 4, (9 + 2 - 3) // 2 + 1 = 5
    assert flops == 2 * (2 * 5 * 4 * 5) * (3 * 3 * 3)  # output values x (C_in x kh x kw) multiply-adds each


def test_the_int8_linear_and_the_cpu_attention_kernel_are_counted_too():
    from torch.ao.quantization import quantize_dynamic

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        int8 = quantize_dynamic(nn.Sequential(nn.Linear(64, 32)), {nn.Linear}, dtype=torch.qint8)
    assert count_flops(lambda: int8(torch.randn(3, 5, 64)))[0] == 2 * 15 * 64 * 32
    q, k = torch.randn(1, 2, 10, 8), torch.randn(1, 2, 12, 8)
    flops, _ = count_flops(lambda: nn.functional.scaled_dot_product_attention(q, k, k))
    assert flops == 2 * 2 * (2 * 10 * 12 * 8)  # 2 heads x 2 products (Q K^T, then times V) of 10 x 12 x 8 multiply-adds


class _TwoStages(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.camera_encoder, self.planner = nn.Linear(8, 16), nn.Linear(16, 4)

    def predict(self, x: torch.Tensor) -> torch.Tensor:
        return self.planner(torch.relu(self.camera_encoder(x)) @ torch.eye(16))  # the eye product: no stage's


def test_stage_meter_gives_each_stage_its_own_flops_and_the_total_all_of_them():
    model = _TwoStages()
    with flop_counter() as counter, stage_meter(model, counter.get_total_flops) as flops:
        model.predict(torch.randn(3, 8))
    assert flops["camera_encoder"] == 2 * 3 * 8 * 16 and flops["planner"] == 2 * 3 * 16 * 4
    assert flops["lidar_encoder"] == 0 and flops["llm_prefill"] == 0
    assert flops["total"] == 2 * 3 * 8 * 16 + 2 * 3 * 16 * 16 + 2 * 3 * 16 * 4


def test_gemm_rate_is_positive_and_the_fraction_is_the_achieved_rate_over_it():
    assert gemm_rate("fp32", torch.device("cpu"), size=64, seconds=0.0) > 0
    rates = {"fp32": 1e9, "int8": 4e9}
    assert bound_fraction(2e9, 4.0, rates, "fp32") == pytest.approx(0.5)
    assert bound_fraction(2e9, 4.0, rates, "bf16") == pytest.approx(0.5)  # bf16 not measured: fp32's rate
    assert (
        bound_dtype("fp32", "int8", "llm_prefill") == "int8" and bound_dtype("fp32", "int8", "camera_encoder") == "fp32"
    )
    assert bound_dtype("bf16", "none", "bridge") == "bf16"
