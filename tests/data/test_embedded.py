"""The embedded default needs no preparation: its synthetic benchmark is built in the default data folder only."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from wild_drive.config import config_dir
from wild_drive.data.embedded import prepare_embedded_data, should_build

pytestmark = pytest.mark.usefixtures("one_thread")  # tests/conftest.py


@pytest.fixture(autouse=True)
def default_paths(monkeypatch):
    for name in ("WILD_DRIVE_ROOT", "WILD_DRIVE_DATA"):
        monkeypatch.delenv(name, raising=False)


def train_config(*overrides: str):
    with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
        return compose("train", overrides=list(overrides))


def test_the_tiny_recipe_builds_where_the_default_data_folder_has_no_manifest(tmp_path):
    cfg = train_config("+experiment=wild_drive_tiny", f"paths.root_dir={tmp_path}")
    assert cfg.build_if_missing == "mini" and Path(cfg.data.manifest_dir) == tmp_path / "data" / "orc2p"
    assert should_build(cfg)
    assert not should_build(
        train_config("+experiment=wild_drive_0_5b", f"paths.root_dir={tmp_path}")
    )  # real weights, real data


@pytest.mark.slow
def test_a_fresh_checkout_gets_the_synthetic_benchmark_built_and_says_where(tmp_path, capsys, tiny_world):
    """The tiny preset's world (the session's, copied: the synth command keeps a world of its own fingerprint) and its
    OR-C2P built for real by the demo's commands."""
    import shutil

    data = tmp_path / "data"
    shutil.copytree(tiny_world, data / "synth-tiny")
    cfg = train_config("+experiment=wild_drive_tiny", f"paths.root_dir={tmp_path}", "build_if_missing=tiny")
    built = prepare_embedded_data(cfg)
    assert built == (data / "orc2p").resolve()
    assert (data / "synth-tiny" / "world.json").is_file()
    from wild_drive.data.dataset import read_manifest

    for split in ("training", "validation", "testing"):
        assert read_manifest(data / "orc2p" / f"{split}.jsonl"), split
    said = capsys.readouterr().out
    assert f"{data / 'orc2p' / 'training.jsonl'} does not exist: building the synthetic benchmark" in said
    assert str(data.resolve()) in said and "wild_drive.synth preset=tiny" in said
    assert prepare_embedded_data(cfg) is None  # built: nothing more to do


@pytest.mark.parametrize("how", ["override", "environment"])
def test_real_data_paths_are_never_written_and_the_missing_manifest_is_named(tmp_path, monkeypatch, how):
    real = tmp_path / "orad"
    real.mkdir()
    overrides = ["+experiment=wild_drive_tiny", f"paths.root_dir={tmp_path}"]
    if how == "override":
        overrides.append(f"paths.data_dir={real}")
    else:
        monkeypatch.setenv("WILD_DRIVE_DATA", str(real))
    cfg = train_config(*overrides)
    assert cfg.build_if_missing and not should_build(cfg)
    assert prepare_embedded_data(cfg) is None
    assert not any(real.iterdir()) and not (tmp_path / "data").exists()
    from omegaconf import OmegaConf

    from wild_drive.training.datamodule import ORC2PDataModule

    datamodule = ORC2PDataModule(**OmegaConf.to_container(cfg.data, resolve=True))
    with pytest.raises(FileNotFoundError, match=f"manifest {real / 'orc2p' / 'training.jsonl'} does not exist"):
        datamodule.manifest("training")
