"""Checkpoints: bit-exact round trips, strict checks with named keys, official import/export and its errors."""

from __future__ import annotations

import errno
import pickle
from pathlib import Path
from typing import Any, Dict

import pytest
import torch

from flowdrive_planner.features.normalize import NormalizationStats, official_stats
from flowdrive_planner.model import (
    CheckpointError,
    FlowDriveNet,
    ModelConfig,
    export_official_checkpoint,
    import_official_checkpoint,
    load_checkpoint,
    read_checkpoint,
    save_checkpoint,
)
from flowdrive_planner.model import checkpoint as checkpoint_module
from tests.disk_full import file_size_limit
from tests.model.scenes import scene_batch, shared_net
from tests.training.helpers import TINY


def _outputs(net: FlowDriveNet) -> torch.Tensor:
    generator = torch.Generator().manual_seed(1)
    x, t = torch.randn(6, 40, 4, generator=generator), torch.rand(6, generator=generator)
    with torch.no_grad():
        return net.velocity(x, t, net.encode(scene_batch(range(3))).repeat_interleave(2))


def _assert_same_weights(a: FlowDriveNet, b: FlowDriveNet) -> None:
    sa, sb = a.state_dict(), b.state_dict()
    assert list(sa) == list(sb)
    for name in sa:
        assert torch.equal(sa[name], sb[name]), name


def test_round_trip_is_bit_exact(tmp_path: Path) -> None:
    stats = dict(official_stats())
    stats["lanes_speed_limit"] = ((1.0,), (15.0,))
    config = ModelConfig(decoder_sees_ego_kinematics=True, cross_attention_residual=True)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        net = FlowDriveNet(config, NormalizationStats(stats)).eval()
    ema = {"decay": 0.999, "shadow_params": [p.detach().clone() for p in net.parameters()]}
    path = save_checkpoint(tmp_path / "run" / "net.pt", net, ema_state=ema, extra={"epoch": 3, "tags": ["a"]})
    assert path == tmp_path / "run" / "net.pt"
    assert [p.name for p in path.parent.iterdir()] == ["net.pt"]  # no temporary file left behind
    contents = read_checkpoint(path)
    loaded = contents.net
    assert not loaded.training
    assert loaded.config == config and loaded.stats == net.stats
    _assert_same_weights(net, loaded)
    assert torch.equal(_outputs(net), _outputs(loaded))
    assert contents.extra == {"epoch": 3, "tags": ["a"]} and contents.format_version == 1
    assert contents.ema_state is not None and contents.ema_state["decay"] == 0.999
    assert all(torch.equal(a, b) for a, b in zip(contents.ema_state["shadow_params"], ema["shadow_params"]))
    # overwriting replaces the file atomically
    save_checkpoint(path, shared_net(9))
    _assert_same_weights(load_checkpoint(path), shared_net(9))


def _tampered(tmp_path: Path, edit: Any) -> Path:
    path = save_checkpoint(tmp_path / "good.pt", shared_net(0))
    payload: Dict[str, Any] = torch.load(path, weights_only=True)
    edit(payload)
    bad = tmp_path / "bad.pt"
    torch.save(payload, bad)
    return bad


def test_mismatched_state_dict_names_the_keys(tmp_path: Path) -> None:
    def edit(payload: Dict[str, Any]) -> None:
        state = payload["state_dict"]
        del state["decoder.pos_emb"]
        state["decoder.surplus"] = torch.zeros(1)
        state["encoder.pos_emb.weight"] = torch.zeros(192, 8)

    with pytest.raises(CheckpointError) as error:
        load_checkpoint(_tampered(tmp_path, edit))
    message = str(error.value)
    assert "missing keys [decoder.pos_emb]" in message
    assert "unexpected keys [decoder.surplus]" in message
    assert "encoder.pos_emb.weight: expected (192, 7), got (192, 8)" in message


def test_config_mismatch_is_reported(tmp_path: Path) -> None:
    def edit(payload: Dict[str, Any]) -> None:
        payload["config"]["decoder_depth"] = 2  # weights of 3 blocks no longer fit

    with pytest.raises(CheckpointError, match=r"unexpected keys \[decoder\.blocks\.2\."):
        load_checkpoint(_tampered(tmp_path, edit))

    def edit_bad_field(payload: Dict[str, Any]) -> None:
        payload["config"]["bogus"] = True

    with pytest.raises(CheckpointError, match=r"invalid config or normalization.*bogus"):
        load_checkpoint(_tampered(tmp_path, edit_bad_field))


def test_foreign_files_fail_clearly(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("not a checkpoint")
    with pytest.raises(CheckpointError, match="not a torch weights file loadable with weights_only=True"):
        load_checkpoint(text)
    unsafe = tmp_path / "unsafe.pt"
    with unsafe.open("wb") as stream:
        pickle.dump({"callable": print}, stream, protocol=2)
    with pytest.raises(CheckpointError, match="not a torch weights file"):
        load_checkpoint(unsafe)
    other = tmp_path / "other.pt"
    torch.save({"model": {"w": torch.zeros(1)}}, other)
    with pytest.raises(CheckpointError, match=r"not a flowdrive checkpoint .*found \['model'\]"):
        load_checkpoint(other)
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_checkpoint(tmp_path / "absent.pt")
    newer = _tampered(tmp_path, lambda payload: payload.update(format_version=99))
    with pytest.raises(CheckpointError, match=r"format_version expected 1\.\.1, got 99"):
        load_checkpoint(newer)


def test_unloadable_extra_is_rejected_at_save(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match=r"extra\['bad'\]: expected tensors.*got builtin_function_or_method"):
        save_checkpoint(tmp_path / "x.pt", shared_net(0), extra={"bad": print})
    assert not list(tmp_path.iterdir())


def test_official_export_import_round_trip(tmp_path: Path) -> None:
    net = shared_net(2)
    path = export_official_checkpoint(tmp_path / "official.pth", net)
    payload = torch.load(path, weights_only=True)
    assert len(payload["ema_encoder_state_dict"]["shadow_params"]) == 152
    assert len(payload["ema_decoder_state_dict"]["shadow_params"]) == 99
    # stored in the official sign convention (noise - data)
    assert torch.equal(
        payload["ema_decoder_state_dict"]["shadow_params"][95], -net.decoder.final_layer.output_linear.weight
    )
    imported = import_official_checkpoint(path)
    assert not imported.training
    _assert_same_weights(net, imported)
    with pytest.raises(CheckpointError, match=r"official FlowDrive checkpoint.*flowdrive import-official"):
        load_checkpoint(path)
    # the legacy decoder key is accepted
    payload["ema_state_dict"] = payload.pop("ema_decoder_state_dict")
    legacy = tmp_path / "legacy.pth"
    torch.save(payload, legacy)
    _assert_same_weights(net, import_official_checkpoint(legacy))


def test_truncated_or_misshapen_official_lists_fail(tmp_path: Path) -> None:
    path = export_official_checkpoint(tmp_path / "official.pth", shared_net(0))
    payload = torch.load(path, weights_only=True)
    payload["ema_decoder_state_dict"]["shadow_params"].pop()
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=r"ema_decoder_state_dict.shadow_params: expected 99 tensors .*got 98"):
        import_official_checkpoint(path)
    payload = torch.load(export_official_checkpoint(path, shared_net(0)), weights_only=True)
    payload["ema_encoder_state_dict"]["shadow_params"][150] = torch.zeros(192, 8)
    torch.save(payload, path)
    with pytest.raises(
        CheckpointError, match=r"shadow_params\[150\] \(pos_emb.weight\): expected shape \(192, 7\), got \(192, 8\)"
    ):
        import_official_checkpoint(path)
    del payload["ema_encoder_state_dict"]
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match="expected key 'ema_encoder_state_dict'"):
        import_official_checkpoint(path)
    ours = save_checkpoint(tmp_path / "ours.pt", shared_net(0))
    with pytest.raises(CheckpointError, match="already a flowdrive checkpoint"):
        import_official_checkpoint(ours)


def test_reference_checkpoint_truncated(tmp_path: Path, reference_dir: Path) -> None:
    payload = torch.load(reference_dir / "official_checkpoint_seed0.pth", weights_only=True)
    payload["ema_encoder_state_dict"]["shadow_params"] = payload["ema_encoder_state_dict"]["shadow_params"][:100]
    path = tmp_path / "truncated.pth"
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match="expected 152 tensors in the official parameter order, got 100"):
        import_official_checkpoint(path)


def test_import_with_extra_parameters_keeps_them_at_init(tmp_path: Path) -> None:
    net = shared_net(1)
    path = export_official_checkpoint(tmp_path / "official.pth", net)
    flagged = import_official_checkpoint(path, config=ModelConfig(decoder_sees_ego_kinematics=True))
    assert not flagged.decoder.ego_kinematics_emb.weight.any()  # type: ignore[union-attr]
    assert torch.equal(flagged.decoder.pos_emb, net.decoder.pos_emb)


def test_a_config_claiming_huge_sizes_is_refused_before_any_network_is_built(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A small real checkpoint whose config is edited to hidden_dim 65536 (the real network would take ~20 GB).
    with torch.random.fork_rng():
        torch.manual_seed(0)
        small = FlowDriveNet(TINY)
    path = save_checkpoint(tmp_path / "small.pt", small)
    payload: Dict[str, Any] = torch.load(path, weights_only=True)
    payload["config"]["hidden_dim"] = 65536
    huge = tmp_path / "huge.pt"
    torch.save(payload, huge)

    def never(*args: Any, **kwargs: Any) -> FlowDriveNet:
        raise AssertionError("the network was built before the shapes were checked")

    monkeypatch.setattr(checkpoint_module, "FlowDriveNet", never)
    with pytest.raises(CheckpointError) as error:
        read_checkpoint(huge)
    message = str(error.value)
    assert "state_dict does not match the network built from its config" in message
    assert "encoder.lane_encoder.emb_project.fc1.bias: expected (65536,), got (32,)" in message


def _nan_weight(payload: Dict[str, Any]) -> None:
    payload["state_dict"]["decoder.pos_emb"][0, 0, 0] = float("nan")


def test_non_finite_weights_are_refused_unless_allowed(tmp_path: Path) -> None:
    bad = _tampered(tmp_path, _nan_weight)
    for load in (read_checkpoint, load_checkpoint):
        with pytest.raises(
            CheckpointError, match=r"non-finite values \(NaN or inf\) in \[state_dict\['decoder.pos_emb'\]\]"
        ):
            load(bad)
    net = load_checkpoint(bad, allow_non_finite=True)
    assert torch.isnan(net.decoder.pos_emb).sum() == 1

    def infinite_ema(payload: Dict[str, Any]) -> None:
        payload["ema_state"] = {"shadow": {"decoder.pos_emb": torch.full((2,), float("inf"))}, "num_updates": 3}

    with pytest.raises(CheckpointError, match=r"in \[ema_state\['shadow'\]\['decoder.pos_emb'\]\]"):
        read_checkpoint(_tampered(tmp_path, infinite_ema))
    assert read_checkpoint(_tampered(tmp_path, infinite_ema), allow_non_finite=True).ema_state is not None


def test_non_finite_official_weights_are_refused_unless_allowed(tmp_path: Path) -> None:
    path = export_official_checkpoint(tmp_path / "official.pth", shared_net(0))
    payload = torch.load(path, weights_only=True)
    payload["ema_decoder_state_dict"]["shadow_params"][3][0] = float("nan")
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=r"non-finite .* in \[ema_decoder_state_dict.shadow_params\[3\]\]"):
        import_official_checkpoint(path)
    assert import_official_checkpoint(path, allow_non_finite=True) is not None


def test_a_full_disk_during_a_save_keeps_the_old_file_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "net.pt", shared_net(0))
    before = path.read_bytes()
    with file_size_limit(len(before) // 2), pytest.raises(OSError) as error:  # torch.save: RuntimeError inside
        save_checkpoint(path, shared_net(9))
    assert error.value.errno == errno.EFBIG and error.value.filename == str(path)
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["net.pt"]
