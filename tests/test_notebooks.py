"""The notebooks in notebooks/ execute top to bottom on the tiny preset and show what they are about.

Each runs in a real kernel of this interpreter (a kernel spec written for ``sys.executable``, so neither a
``python`` on PATH nor a user's own ``python3`` kernel decides which environment imports wild_drive), in a temporary
working directory, with one temporary folder for the world, benchmark and runs they share
(``WILD_DRIVE_NOTEBOOK_DIR``, its world the session's ``tiny_world``). The committed files must be executed (their outputs are the documentation) and small.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import nbformat
import pytest

from wild_drive.batch import SLOTS

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = ("01_explore_data", "02_model_walkthrough", "03_results")
MAX_BYTES = 2_000_000  # all notebooks together, outputs included


def _outputs(notebook, tag: str | None = None) -> list[dict]:
    cells = [c for c in notebook.cells if c.cell_type == "code" and (tag is None or tag in c.metadata.get("tags", []))]
    if tag is not None:
        assert cells, f"no cell tagged {tag!r}"
    return [o for cell in cells for o in cell.get("outputs", [])]


def _text(outputs: list[dict]) -> str:
    return "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream" and o.get("name") == "stdout")


def _images(outputs: list[dict]) -> int:
    return sum("image/png" in o.get("data", {}) for o in outputs)


def test_the_notebooks_are_committed_executed_and_small():
    paths = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
    assert [p.stem for p in paths] == list(NAMES)
    for path in paths:
        notebook = nbformat.read(path, as_version=4)
        code = [c for c in notebook.cells if c.cell_type == "code"]
        assert all(c.get("execution_count") for c in code), f"{path.name} is not committed executed"
        assert not any(o.get("output_type") == "error" for o in _outputs(notebook)), f"{path.name} holds an error"
    assert sum(p.stat().st_size for p in paths) < MAX_BYTES


@pytest.fixture(scope="module")
def kernel_specs(tmp_path_factory: pytest.TempPathFactory):
    """A kernel spec manager whose one ``python3`` kernel is this interpreter's ipykernel."""
    from ipykernel.kernelspec import write_kernel_spec
    from jupyter_client.kernelspec import KernelSpecManager

    root = tmp_path_factory.mktemp("kernels")
    write_kernel_spec(str(root / "python3"))  # argv: [sys.executable, "-m", "ipykernel_launcher", ...]
    return KernelSpecManager(kernel_dirs=[str(root)])


@pytest.fixture(scope="module")
def work(tiny_world: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The notebooks' shared folder. Its ``tiny-world`` is the session's ``tiny_world`` (the notebooks write the same
    preset and seed: ``make_world`` finds that world by its fingerprint and keeps it, read-only)."""
    work = tmp_path_factory.mktemp("notebook_work")
    (work / "tiny-world").symlink_to(tiny_world, target_is_directory=True)
    return work


@pytest.fixture
def execute(kernel_specs, work: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    from jupyter_client.manager import KernelManager
    from nbclient import NotebookClient

    monkeypatch.setenv("WILD_DRIVE_NOTEBOOK_DIR", str(work))
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.delenv("WILD_DRIVE_RUNS", raising=False)  # 03 runs its own example

    def run(name: str):
        notebook = nbformat.read(NOTEBOOK_DIR / f"{name}.ipynb", as_version=4)
        manager = KernelManager(kernel_name="python3", kernel_spec_manager=kernel_specs)
        NotebookClient(notebook, km=manager, timeout=600, resources={"metadata": {"path": str(tmp_path)}}).execute()
        errors = [o for o in _outputs(notebook) if o.get("output_type") == "error"]
        assert not errors, f"{name}: {errors[0]['ename']}: {errors[0]['evalue']}"
        return notebook

    return run


@pytest.mark.slow
def test_explore_data_shows_the_slots_the_frames_and_the_trajectories(execute):
    notebook = execute("01_explore_data")
    slots = _text(_outputs(notebook, "slots"))
    assert all(slot in slots for slot in SLOTS)
    assert "caption: Weather:" in slots
    assert _images(_outputs(notebook)) >= 4  # conditions, projection and BEV, label distributions, trajectories


@pytest.mark.slow
def test_model_walkthrough_shows_the_routing_leaving_the_failed_camera(execute):
    notebook = execute("02_model_walkthrough")
    text = _text(_outputs(notebook))
    assert "bridge tokens>" in text and "structured:" in text  # the prompt and the answers
    assert _images(_outputs(notebook)) >= 4  # windows, modes, windows under the failure, the routing shift
    shares = json.loads(_text(_outputs(notebook, "routing-shift")).strip().splitlines()[-1])
    for condition in ("clean", "camera_blackout"):
        for task, share in shares[condition].items():
            assert len(share) == 3 and math.isclose(sum(share), 1.0, abs_tol=1e-6), (condition, task, share)
    # a failed camera is out of every query's choice (the router masks an unavailable expert)
    assert all(share[1] == 0 for share in shares["camera_blackout"].values())


@pytest.mark.slow
def test_results_show_a_table_and_its_plot(execute):
    notebook = execute("03_results")
    outputs = _outputs(notebook, "tables")
    markdown = "".join(o.get("data", {}).get("text/markdown", "") for o in outputs)
    assert "MoRo-Former (availability)" in markdown and "| clean |" in markdown
    assert _images(outputs) == 1
