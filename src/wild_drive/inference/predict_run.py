"""``run_predict(cfg)``: a checkpoint on OR-C2P samples or raw ORAD-3D frames -> one JSON line, one PNG per frame and a
GIF per sequence (``python -m wild_drive.predict``). Under a launcher (``torchrun --nproc_per_node N -m
wild_drive.predict ...``) each process predicts whole sequences and rank 0 writes every record
(:mod:`wild_drive.inference.shard`)."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import torch

log = logging.getLogger(__name__)


def frame_record(base: dict, text: str | None, known: bool, seconds: dict[str, float], size: int) -> dict[str, Any]:
    """``prediction_records``' dict with what ``predict`` adds: slots, mode scores, routing, per-sample seconds."""
    from wild_drive.build.qa import parse_caption
    from wild_drive.inference.figure import routing_summary

    record = dict(base)
    record["known"] = known
    record["slots"] = parse_caption(text, strict=False) if text is not None else None
    record["mode_scores"] = torch.tensor(base["mode_logits"]).softmax(-1).tolist()
    record["routing"] = routing_summary(base)
    record["seconds"] = {stage: value / size for stage, value in seconds.items()}  # the batch's, per sample
    if not known:
        for key in ("labels", "caption", "waypoints", "waypoint_mask", "velocity", "weather", "illumination"):
            record.pop(key, None)
    return record


def run_predict(cfg) -> list[dict[str, Any]]:
    from wild_drive.data.collate import collate
    from wild_drive.inference.decoding import build_decoder, quantize_llm
    from wild_drive.inference.figure import draw, write_gif
    from wild_drive.inference.inputs import batches, read_inputs
    from wild_drive.inference.shard import by_sequence, gather, rank_and_world, same_everywhere
    from wild_drive.inference.timing import stage_timer
    from wild_drive.plugins import discover
    from wild_drive.training.checkpoint import data_options, module_from_checkpoint
    from wild_drive.training.records import prediction_records

    discover(cfg.paths.get("plugins_dir"))
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    decoder = build_decoder(str(cfg.decoding))
    module, checkpoint = module_from_checkpoint(cfg.ckpt)
    trained = data_options(checkpoint)  # the image size and point cap it was trained with ({} for older checkpoints)
    image_size = tuple(cfg.image_size) if cfg.get("image_size") else trained.get("image_size")
    inputs = read_inputs(
        str(cfg.input),
        manifest_dir=cfg.manifest_dir,
        limit=cfg.get("limit"),
        image_size=tuple(image_size) if image_size else None,
        root=cfg.get("root"),
        sequence=cfg.get("sequence"),
        timestamp=cfg.get("timestamp"),
    )
    if not inputs.samples:
        raise ValueError(f"predict input {cfg.input}: no frames")
    rank, world = rank_and_world()
    mine = by_sequence([str(s["sequence"]) for s in inputs.samples], rank, world)  # this process's frames
    model = module.model.eval()
    model.set_routing(module.routing["eval"])
    quantize_llm(model.llm, str(cfg.quantize))
    out_dir = Path(same_everywhere(str(cfg.out_dir), world))
    out_dir.mkdir(parents=True, exist_ok=True)
    size = int(cfg.batch_size)
    max_points = trained.get("max_points")
    predict = lambda batch: model.predict(batch, max_new_tokens=int(cfg.max_new_tokens), decoder=decoder)  # noqa: E731
    with torch.no_grad():
        if cfg.get("warmup", True):  # first calls build caches and pick kernels: not what a frame costs
            predict(collate(inputs.samples[:size], max_points=max_points))
            if hasattr(decoder, "reset"):
                decoder.reset()
        records, figures = [], {}
        for indices in batches(mine, size):
            chunk = [inputs.samples[k] for k in indices]
            batch = collate(chunk, max_points=max_points)
            with stage_timer(model) as seconds:
                texts, pred, bridged = predict(batch)
            for i, base in enumerate(prediction_records(batch, texts, pred, bridged)):
                record = frame_record(base, texts[i] if texts is not None else None, inputs.known, seconds, batch.size)
                record.update({"decoding": str(cfg.decoding), "quantize": str(cfg.quantize)})
                records.append((indices[i], record))
                if cfg.get("figures", True):
                    png = draw(record, chunk[i], out_dir / f"{record['sequence']}_{record['timestamp']}.png")
                    figures.setdefault(record["sequence"], []).append(png)
                log.info(
                    "%s %s: %s (%.3f s)",
                    record["sequence"],
                    record["timestamp"],
                    texts[i] if texts is not None else "-",
                    record["seconds"]["total"],
                )
    if cfg.get("gif", True):
        for sequence, pngs in figures.items():
            if len(pngs) > 1:
                write_gif(pngs, out_dir / f"{sequence}.gif")
    if hasattr(decoder, "acceptance"):
        log.info("speculative decoding: %s", decoder.acceptance())
    records = gather(records, world, rank)  # every record on rank 0, in input order
    if rank != 0:
        return records
    with (out_dir / "predictions.jsonl").open("w", encoding="utf-8") as fh:
        for record in records:
            fh.write(json.dumps(record) + "\n")
    shards = f" by {world} processes" if world > 1 else ""
    print(f"{len(records)} frames of {inputs.kind} {inputs.name}{shards}: predictions and figures in {out_dir}")
    return records
