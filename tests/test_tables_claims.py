"""The paper's claims checked against collected tables: held, failed (with the numbers), not measured; the results
page written by ``python -m wild_drive.tables --results``."""

from __future__ import annotations

import json

import pytest

from wild_drive.tables.__main__ import main as write_tables
from wild_drive.tables.claims import CLAIMS, FAILED, HELD, NOT_MEASURED, verdicts
from wild_drive.tables.collect import collect
from wild_drive.tables.spec import TABLES


def _report(slots: float, bleu4: float, bert_p: float, fde: float = 5.0, routing=None) -> dict:
    report = {
        "samples": 4,
        "slot_accuracy": {"mean": slots},
        "captioning": {"bleu1": 50.0, "bleu2": 40.0, "bleu4": bleu4},
        "bertscore": {"model": "m", "num_layers": 6, "precision": bert_p, "f1": bert_p},
        "planning": {"fde_10s": fde, "min_ade": fde / 2},
    }
    if routing is not None:
        report["routing_share"] = dict(zip(("lidar", "camera", "fusion"), routing))
    return report


@pytest.fixture
def runs(tmp_path, write_json):
    runs = tmp_path / "runs"
    seed = runs / "seed0"
    write_json(seed / "wild_drive_tiny" / "clean.json", _report(0.70, 20.0, 0.90, routing=(0.2, 0.3, 0.5)))
    write_json(seed / "qformer_tiny" / "clean.json", _report(0.60, 25.0, 0.80))  # higher B-4 than MoRo-Former
    write_json(seed / "camera_only_tiny" / "clean.json", _report(0.50, 10.0, 0.70))
    write_json(seed / "lidar_only_tiny" / "clean.json", _report(0.55, 12.0, 0.75))
    write_json(seed / "wild_drive_tiny" / "camera_blackout.json", _report(0.50, 1.0, 0.5, routing=(0.9, 0.0, 0.1)))
    write_json(seed / "qformer_tiny" / "camera_blackout.json", _report(0.40, 1.0, 0.5))
    write_json(
        seed / "wild_drive_tiny" / "lidar_failure.json", _report(0.45, 1.0, 0.5, routing=(0.3, 0.6, 0.1))
    )  # LiDAR share up
    write_json(seed / "qformer_tiny" / "lidar_failure.json", _report(0.50, 1.0, 0.5))
    return runs


def _lines(runs):
    return {name: collect(runs, TABLES[name], [0]) for name in ("captioning", "ablation", "planning", "bridges")}


def test_each_claim_is_held_failed_or_not_measured_by_its_numbers(runs):
    found = {v.claim.name: v for v in verdicts(_lines(runs))}
    assert set(found) == {c.name for c in CLAIMS}
    # 25 > 20 on B-4: MoRo-Former over Q-Former fails, though it wins on slot accuracy and BERT-P
    moro = found["MoRo-Former over Q-Former"]
    assert moro.status == FAILED
    assert any(d.startswith("B-4:") and "20.00 not > " in d and "25.00" in d for d in moro.details)
    assert any(d.startswith("slot acc. %:") and "70.00 > " in d for d in moro.details)
    assert found["camera + LiDAR over either alone"].status == HELD  # 60 > 50, 55; 25 > 10, 12; 80 > 70, 75
    # camera blackout 50 > 40 holds; LiDAR failure 45 < 50 fails
    assert found["more stable under single-sensor failure"].status == FAILED
    # LiDAR share 20 -> 90 under camera blackout (held); camera share 30 -> 60 under LiDAR failure (held)
    shift = found["routing moves away from a failed sensor"]
    assert shift.status == HELD and any(
        d.startswith("LiDAR % (camera_blackout)") and "90.00 > " in d for d in shift.details
    )
    # no planners: not measured; no LLaVA row, but B-4 20 < 25 against the Q-Former fails the claim all the same
    captions = found["Wild-Drive captions best"]
    assert captions.status == FAILED and captions.details[-1] == "no value yet for LLaVA-like (MLP projector, camera)"
    # FDE@10s 5.0 against the Q-Former's 5.0: a tie is no win
    bev_llm = found["MoRo-Former's GRU over BEV-LLM-GRU"]
    assert bev_llm.status == FAILED and any(
        d.startswith("FDE@10s (m):") and "5.00 not < " in d for d in bev_llm.details
    )
    classic = found["LLM-based GRU over the classic planners"]  # the planners have not run
    assert classic.status == NOT_MEASURED and "MultiPath" in classic.details[-1]
    assert {v.status for v in verdicts({})} == {NOT_MEASURED}  # nothing ran: no claim held or failed


def test_the_results_page_holds_the_claims_the_time_and_every_table(runs, tmp_path):
    (runs / "timings.jsonl").write_text(
        "\n".join(
            json.dumps(r)
            for r in (
                {"job": "seed 0 encoder stage", "seconds": 120.0, "ok": True},
                {"job": "seed 0 qformer_tiny training", "seconds": 60.0, "ok": False},
                {"job": "seed 0 qformer_tiny training", "seconds": 240.0, "ok": True},
                {"job": "seed 2 encoder stage", "seconds": 30.0, "ok": True},
            )
        )
        + "\nnot json\n"
    )
    page = tmp_path / "docs" / "results.md"
    assert (
        write_tables(
            ["--runs", str(runs), "--out", str(tmp_path / "docs" / "tables"), "--results", str(page), "--seeds", "0"]
        )
        == 0
    )
    text = page.read_text()
    assert "seed 0: 6.0 min of jobs that finished, 1.0 min in failed or interrupted ones" in text
    assert "seed 2" not in text  # a seed left out of --seeds is left out of the time too
    assert "2 of 7 held" in text and "| MoRo-Former over Q-Former |" in text and "**failed**" in text
    assert (
        "![captioning](tables/captioning.png)" in text and (tmp_path / "docs" / "tables" / "captioning.png").is_file()
    )
    for table in TABLES.values():
        assert f"### {table.title}" in text
