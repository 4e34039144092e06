"""The encoder token cache (``data.encoder_cache``): a row from an encoder stage trains on the tokens its frozen
encoders would give, a cache of other encoders or a half-written one is never read, and the encoders still run where
nothing is cached."""

from __future__ import annotations

import contextlib
from pathlib import Path

import pytest
import torch

from wild_drive.data.collate import collate
from wild_drive.training.encoder_cache import attach_tokens, cached_kinds, encoder_cache

ROW = (
    "phase=phase1",
    "data.augmentations=[mirror]",
    "phase.phase1_modality_drop=true",
    "phase.phase1_encoder_epochs=0",
)


@pytest.fixture(scope="module")
def stage(smoke_config, tiny_orc2p, tmp_path_factory) -> Path:
    """An encoder stage's checkpoint: a smoke model's weights (its encoders random, fixed)."""
    from wild_drive.training.run import build_phase

    torch.manual_seed(0)
    module = build_phase(smoke_config(f"paths.data_dir={tiny_orc2p}", "phase=phase1"), 1)[0]
    path = tmp_path_factory.mktemp("stage") / "last.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams)}, path)
    return path


@pytest.fixture
def row(smoke_config, tiny_orc2p, stage):
    """``row(*overrides)``: a phase-1 module from the stage, set as training sets it, and its datamodule set up."""
    from wild_drive.training.run import build_phase

    def build(*overrides: str):
        cfg = smoke_config(f"paths.data_dir={tiny_orc2p}", f"encoders_from={stage}", *ROW, *overrides)
        torch.manual_seed(0)
        module, data = build_phase(cfg, 1)
        module.log = lambda *a, **k: None  # no trainer here
        module.on_train_epoch_start()  # the encoders' gradient off, as in training
        module.train()
        data.setup("fit")
        return cfg, module, data

    return build


def _attach(module, data, folder: Path) -> None:
    attach_tokens(module, data, folder, precision="32-true", context=contextlib.nullcontext)


def _calls(model) -> dict[str, int]:
    counts = {"camera": 0, "lidar": 0}
    for kind in counts:
        getattr(model, f"{kind}_encoder").register_forward_hook(lambda *_, k=kind: counts.__setitem__(k, counts[k] + 1))
    return counts


def test_cached_and_uncached_steps_give_the_same_loss(row, tmp_path, one_thread):
    _, module, data = row()
    dataset = data.dataset("training")
    frames = range(12)
    samples = [dataset[i] for i in frames]
    assert any(s.get("mirrored") for s in samples) and not all(s.get("mirrored") for s in samples)
    assert not all(s["camera_present"] for s in samples) and not all(s["lidar_present"] for s in samples)
    plain = collate(samples)
    _attach(module, data, tmp_path)
    cached = collate([dataset[i] for i in frames])  # the same transforms: the seeds are (seed, epoch, index)
    assert {"camera_tokens", "lidar_tokens"} <= set(cached.extras)
    assert torch.equal(cached.camera_present, plain.camera_present) and torch.equal(cached.image, plain.image)
    calls = _calls(module.model)
    losses = []
    for batch in (plain, cached):
        torch.manual_seed(1)  # the same sampled routing
        losses.append(float(module.training_step(batch, 0).detach()))
    assert calls == {"camera": 1, "lidar": 1}  # the cached step ran neither encoder
    # equal up to float rounding: an encoder's output for a frame moves by an ulp with the batch it is computed in
    assert losses[1] == pytest.approx(losses[0], rel=1e-5)


def test_a_dropped_sensors_cached_tokens_are_the_encoders_output_for_the_dropped_input(row, tmp_path, one_thread):
    _, module, data = row()
    dataset = data.dataset("training")
    samples = [dataset[i] for i in range(12)]
    plain = collate(samples)
    _attach(module, data, tmp_path)
    stores = dataset.encoder_tokens
    model = module.model
    with torch.no_grad():  # what the encoders give the dropped samples today: a black image, an empty cloud
        camera = model.camera_encoder(plain.image)
        lidar = model.lidar_encoder(plain.points, plain.points_mask)
    for kind, grids, present in (("camera", camera, plain.camera_present), ("lidar", lidar, plain.lidar_present)):
        for i in torch.nonzero(~present).flatten().tolist():
            assert plain.image[i].abs().sum() == 0 if kind == "camera" else not plain.points_mask[i].any()
            torch.testing.assert_close(stores[kind].grid(i, samples[i]), grids[i], rtol=1e-5, atol=1e-6)
    # and downstream the drop is the mask it was: the dropped sensor's tokens are invalid in the fused sequence
    cached = collate([dataset[i] for i in range(12)])
    with torch.no_grad():
        scene = model.encode(cached)
    assert torch.equal(scene.camera_valid.any(1), cached.camera_present)
    assert torch.equal(scene.lidar_valid.any(1), cached.lidar_present)


def test_a_cache_made_under_other_encoder_weights_is_rebuilt(row, tmp_path, one_thread):
    _, module, data = row()
    dataset = data.dataset("training")
    _attach(module, data, tmp_path)
    first = dataset.encoder_tokens["lidar"]
    files = sorted(p.name for p in tmp_path.iterdir())
    assert [f.split("-")[:2] for f in files] == [
        ["camera", "training"],
        ["camera", "validation"],
        ["lidar", "training"],
        ["lidar", "validation"],
    ]
    with torch.no_grad():  # another encoder stage's LiDAR encoder
        next(module.model.lidar_encoder.parameters()).add_(0.5)
    dataset.encoder_tokens = {}
    _attach(module, data, tmp_path)
    second = dataset.encoder_tokens["lidar"]
    assert second.fingerprint["inputs"]["weights"] != first.fingerprint["inputs"]["weights"]
    assert not torch.equal(second.tokens, first.tokens)
    again = sorted(p.name for p in tmp_path.iterdir())
    lidar_files = [f for f in again if f.startswith("lidar-training")]
    assert len(lidar_files) == 2 and set(files) < set(again)  # the camera's files were read again, not rebuilt
    # a file of the old weights where this one's should be is not trusted either
    old = next(tmp_path / f for f in files if f.startswith("lidar-training"))
    new = next(tmp_path / f for f in lidar_files if tmp_path / f != old)
    expected = second.tokens.clone()  # the store maps its file: read it before the file is replaced
    new.unlink()
    new.write_bytes(old.read_bytes())
    dataset.encoder_tokens = {}
    _attach(module, data, tmp_path)
    assert torch.equal(dataset.encoder_tokens["lidar"].tokens, expected)


def test_a_half_written_cache_is_not_read(row, tmp_path, monkeypatch, one_thread):
    from wild_drive.data import encoder_tokens

    _, module, data = row()
    dataset = data.dataset("validation")
    real_save = torch.save

    def dies_half_way(payload, fh):
        fh.write(b"PK\x03\x04" + b"\0" * 4096)
        raise KeyboardInterrupt  # the job is killed while it writes

    monkeypatch.setattr(encoder_tokens.torch, "save", dies_half_way)
    with pytest.raises(KeyboardInterrupt):
        _attach(module, data, tmp_path)
    assert list(tmp_path.iterdir()) == []  # nothing a later run would find
    monkeypatch.setattr(encoder_tokens.torch, "save", real_save)
    _attach(module, data, tmp_path)
    expected = {k: s.tokens.clone() for k, s in dataset.encoder_tokens.items()}
    for path in tmp_path.glob("*-validation-*.pt"):  # cut short by other means (a full disk, a copy stopped)
        head = path.read_bytes()[:1000]
        path.unlink()  # a new file: the stores attached above map the old one
        path.write_bytes(head)
    dataset.encoder_tokens = {}
    _attach(module, data, tmp_path)
    assert {k: torch.equal(s.tokens, expected[k]) for k, s in dataset.encoder_tokens.items()} == {
        "camera": True,
        "lidar": True,
    }


def test_only_fixed_encoders_of_cacheable_splits_are_cached(row, smoke_config, tiny_orc2p, tmp_path):
    from wild_drive.training.run import build_phase

    cfg, module, data = row("data.encoder_cache=auto")
    callback = encoder_cache(cfg, module, data)
    assert callback is not None and callback.folder == Path(cfg.encoders_from).parent / "encoder_tokens"
    assert encoder_cache(*row()) is None  # the default: the encoders run every step
    assert cached_kinds(*row("data.max_points=64")[1:]) == ["camera"]  # a per-batch subsample of the clouds
    warm = smoke_config(f"paths.data_dir={tiny_orc2p}", "phase=phase1", "data.encoder_cache=auto")
    module_w, data_w = build_phase(warm, 1)  # encoders that train in this phase
    assert cached_kinds(module_w, data_w) == [] and encoder_cache(warm, module_w, data_w) is None
    module_2, data_2 = build_phase(smoke_config(f"paths.data_dir={tiny_orc2p}", "data.encoder_cache=auto"), 2)
    assert cached_kinds(module_2, data_2) == ["camera", "lidar"]  # phase 2 freezes them
    _, module_c, data_c = row()
    data_c.corruption = {"name": "gaussian_noise", "severity": 3}
    assert cached_kinds(module_c, data_c) == []
    data_c.corruption = None
    data_c.datasets["training"].transforms.append(lambda sample, seed: sample)  # an unknown transform
    _attach(module_c, data_c, tmp_path)
    assert data_c.datasets["training"].encoder_tokens == {} and set(data_c.datasets["validation"].encoder_tokens) == {
        "camera",
        "lidar",
    }


def test_cached_tokens_never_reach_an_encoder_that_trains(row, tmp_path):
    _, module, data = row()
    _attach(module, data, tmp_path)
    batch = collate([data.dataset("training")[i] for i in range(2)])
    module.model.lidar_encoder.requires_grad_(True)
    with pytest.raises(ValueError, match="the lidar encoder trains"):
        module.model.encode(batch)
    with torch.no_grad():
        module.model.encode(batch)  # evaluation: nothing trains
