"""Shared fixtures. ``tiny_world``: a synthetic ORAD-3D root written once per test session; ``one_thread``."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
if os.environ.get("PYTEST_XDIST_WORKER"):  # one of `make test`'s workers (one per core): one thread each, for it
    for _name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # and for the processes it starts
        os.environ.setdefault(_name, "1")

REPO = Path(__file__).resolve().parents[1]
ORFD_SAMPLE = REPO / "tests" / "data" / "orfd-sample" / "y0613_1242"  # real frames, committed (README.md there)


@pytest.fixture(scope="session")
def tiny_world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Root of a ``tiny`` synthetic world (seed 0). Read-only: copy it before breaking files."""
    from wild_drive.synth import make_world

    return make_world(tmp_path_factory.mktemp("tiny_world"), preset="tiny", seed=0)


@pytest.fixture(scope="session")
def tiny_orc2p(tiny_world: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """OR-C2P built from ``tiny_world`` by the real entry point; returns a data dir holding ``orc2p/``."""
    import subprocess
    import sys

    data_dir = tmp_path_factory.mktemp("tiny_data")
    subprocess.run(
        [sys.executable, "-m", "wild_drive.build", f"root={tiny_world}", f"out_dir={data_dir / 'orc2p'}", "poses=file"],
        check=True,
        capture_output=True,
        text=True,
    )
    return data_dir


@pytest.fixture(scope="session")
def orfd_sample() -> Path:
    """The ORFD sequence folder of two real frames committed in ``tests/data/orfd-sample`` (camera, calibration; dense
    depth of the first)."""
    if not ORFD_SAMPLE.is_dir():
        pytest.fail(f"the real ORFD sample is missing at {ORFD_SAMPLE} (it is committed there: a partial checkout?)")
    return ORFD_SAMPLE


TINY_QWEN = {"hidden_size": 64, "num_layers": 2, "num_heads": 4, "num_kv_heads": 2, "intermediate_size": 128, "seed": 0}


@pytest.fixture(scope="session")
def tiny_qwen(pytestconfig):
    """``tiny_qwen(sharp=False, **options)``: a random two-layer ``Qwen2Tiny`` (:data:`TINY_QWEN`, ``options`` over it)
    on the session's cached tokenizer. ``sharp`` redraws its layers' matrices at std 0.3 from the global generator, so
    its answers depend on the bridge tokens (at the default initialisation every prefix gives the same answer)."""
    import torch

    from wild_drive.models.llm.qwen_models import Qwen2Tiny

    cache_dir = str(pytestconfig.cache.mkdir("wild_drive_qwen_tokenizer"))

    def build(*, sharp: bool = False, **options):
        llm = Qwen2Tiny(cache_dir=cache_dir, **{**TINY_QWEN, **options})
        if sharp:
            with torch.no_grad():
                for weight in llm.causal_lm.model.layers.parameters():
                    if weight.dim() == 2:
                        weight.normal_(0.0, 0.3)
        return llm

    return build


@pytest.fixture
def one_thread():
    """Tiny models: intra-op threads only add overhead (5x slower on a busy 2-core machine)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def smoke_config(tmp_path_factory: pytest.TempPathFactory):
    """``smoke_config(*overrides)``: the composed ``train`` config of ``+experiment=smoke`` with Hydra overrides."""
    from hydra import compose, initialize_config_dir

    from wild_drive.config import config_dir

    cache_dir = tmp_path_factory.mktemp("cache")

    def build(*overrides: str):
        with initialize_config_dir(config_dir=config_dir(), version_base="1.3"):
            return compose(
                "train",
                overrides=[
                    "+experiment=smoke",
                    f"paths.cache_dir={cache_dir}",
                    "paths.data_dir=/nonexistent",
                    *overrides,
                ],
            )

    return build


@pytest.fixture(scope="session")
def smoke_components(smoke_config):
    """``smoke_components(*overrides)``: the component configs of ``+experiment=smoke`` with Hydra overrides."""
    from wild_drive.training.run import component_config

    return lambda *overrides: component_config(smoke_config(*overrides))


def _at_epoch(module, epoch: int):
    import lightning as L

    if module._trainer is None:
        module.trainer = L.Trainer(
            logger=False, enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False
        )
    module.trainer.fit_loop.epoch_progress.current.completed = epoch  # what Lightning's current_epoch reads
    return module


@pytest.fixture(scope="session")
def at_epoch():
    """``at_epoch(module, epoch)``: a WildDriveModule whose ``current_epoch`` reads ``epoch`` (no fit loop)."""
    return _at_epoch


def _write_json(path: Path, value) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(value))


@pytest.fixture(scope="session")
def write_json():
    """``write_json(path, value)``: ``value`` as JSON at ``path``, its folders made (a hand-made runs folder)."""
    return _write_json


# the multi-minute end-to-end modules, longest first: with one worker per core (`make test`) they start at once and the
# short tests fill in around them, so the run ends close to its total work / the cores
LONGEST_FIRST = (
    "test_tables_multirun.py",
    "test_tables_suite.py",
    "test_train_e2e.py",
    "test_fault_injection.py",
    "test_ddp.py",
)


def pytest_collection_modifyitems(config, items):
    def order(item):
        name = item.path.name
        return (
            LONGEST_FIRST.index(name) if name in LONGEST_FIRST else len(LONGEST_FIRST),
            item.get_closest_marker("slow") is None,
        )

    items.sort(key=order)  # stable: the collection order within each rank
