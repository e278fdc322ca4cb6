"""ModelConfig: round trip and validation."""

from __future__ import annotations

import pytest

from flowdrive_planner.model import ModelConfig


def test_config_round_trip_and_validation() -> None:
    config = ModelConfig(adaln_zero_init=True, cross_attention_residual=True, hidden_dim=96, num_heads=4)
    assert ModelConfig.from_dict(config.to_dict()) == config
    assert ModelConfig.from_dict({}) == ModelConfig()
    with pytest.raises(ValueError, match=r"ModelConfig: unknown keys \['bogus'\]; expected a subset of \['action_dim'"):
        ModelConfig.from_dict({"bogus": 1})
    with pytest.raises(ValueError, match="hidden_dim: expected a multiple of num_heads=7"):
        ModelConfig(num_heads=7)
    with pytest.raises(ValueError, match=r"dropout: expected a probability in \[0, 1\), got 1\.5"):
        ModelConfig(dropout=1.5)
    with pytest.raises(ValueError, match="horizon: expected a positive int, got 0"):
        ModelConfig(horizon=0)
    with pytest.raises(ValueError, match="adaln_zero_init: expected a bool, got 1"):
        ModelConfig(adaln_zero_init=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"time_scale: expected a finite number > 0, got -1\.0"):
        ModelConfig(time_scale=-1.0)
