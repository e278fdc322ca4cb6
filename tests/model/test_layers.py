"""The shared attention layer: ``nn.MultiheadAttention``'s function on its parameters; the all-padded-row rule;
the sigmoid form of the tanh-GELU."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from flowdrive_planner.model.layers import MultiheadAttention, TanhGELU, allowed_keys, tanh_gelu


def test_allowed_keys_inverts_padding_and_keeps_key_zero_for_empty_rows() -> None:
    padding = torch.tensor([[False, True, False], [True, True, True]])
    allowed = allowed_keys(padding)
    assert allowed.shape == (2, 1, 1, 3)
    assert allowed[0, 0, 0].tolist() == [True, False, True]
    assert allowed[1, 0, 0].tolist() == [True, False, False]  # no valid key: attend to key 0 alone


def test_attention_matches_torch_multihead_attention() -> None:
    generator = torch.Generator().manual_seed(0)
    ours = MultiheadAttention(dim=12, heads=3, dropout=0.0).eval()
    reference = nn.MultiheadAttention(12, 3, batch_first=True).eval()
    with torch.no_grad():
        for parameter in ours.parameters():
            parameter.copy_(torch.randn(parameter.shape, generator=generator))
        reference.load_state_dict(ours.state_dict())  # strict: the same parameter names and shapes
        query = torch.randn(2, 4, 12, generator=generator)  # [B, L, D]
        tokens = torch.randn(2, 5, 12, generator=generator)  # [B, N, D]
        padding = torch.tensor([[False, False, True, False, True], [False, True, True, True, True]])
        expected, _ = reference(query, tokens, tokens, key_padding_mask=padding)
        torch.testing.assert_close(ours(query, tokens, allowed_keys(padding)), expected, rtol=0, atol=1e-5)
        expected_self, _ = reference(query, query, query)
        torch.testing.assert_close(ours.self_attention(query), expected_self, rtol=0, atol=1e-5)
        k, v = ours.project_key_value(tokens)  # the cached form: project once, attend later
        assert k.shape == v.shape == (2, 3, 5, 4) and k.is_contiguous()
        cached = ours.attend(ours.project_query(query), k, v, allowed_keys(padding))
        assert torch.equal(cached, ours(query, tokens, allowed_keys(padding)))


def test_tanh_gelu_equals_torch_tanh_gelu_and_keeps_its_input() -> None:
    x = torch.linspace(-12.0, 12.0, 200_001)
    before = x.clone()
    torch.testing.assert_close(tanh_gelu(x), F.gelu(x, approximate="tanh"), rtol=0, atol=5e-7)
    assert torch.equal(x, before)  # the in-place steps work on a new tensor
    module = TanhGELU()
    assert not list(module.parameters()) and module.state_dict() == {}


def test_tanh_gelu_gradient_matches_torch() -> None:
    x = torch.linspace(-6.0, 6.0, 10_001, requires_grad=True)
    (grad,) = torch.autograd.grad(tanh_gelu(x).sum(), x)
    (expected,) = torch.autograd.grad(F.gelu(x, approximate="tanh").sum(), x)
    torch.testing.assert_close(grad, expected, rtol=0, atol=4e-6)  # a few ulps of the derivative (<= 1.13)
