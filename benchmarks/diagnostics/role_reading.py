"""What the ``cells_roles`` obstacle head finds: each listed obstacle's role as the head reads its BEV cell.

For every obstacle that ``labels/<ts>.json`` lists ahead (``obstacles_ahead``: its centre, its role under the
world's rule, ``corridor`` / ``beside`` / ``off``) and whose centre lies on the BEV grid, the head's answer at
that cell (none, corridor, beside, off), counted by true role and range bin (the caption's near < 10 m, mid
10-25 m, far 25-40 m). An obstacle the head answers "none" for is one the encoders do not see there.

    .venv/bin/python benchmarks/diagnostics/role_reading.py --ckpt RUN/train/phase1/checkpoints/last.ckpt --data-dir DATA [--split training]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks/: the shared helpers (common.py)

from common import checkpoint_parser, tiny_config
from wild_drive.data.obstacle_location import ROLE_CODES

ROLES = ("none", *ROLE_CODES)  # by code: 0 none, 1 corridor, 2 beside, 3 off
RANGES = (("near", 0.0, 10.0), ("mid", 10.0, 25.0), ("far", 25.0, 40.5))


def main() -> None:
    args = checkpoint_parser(__doc__, "a checkpoint with obstacle_head cells_roles").parse_args()

    import torch
    from omegaconf import OmegaConf

    from wild_drive.models.heads.obstacle_targets import object_cells
    from wild_drive.plugins import discover
    from wild_drive.training.datamodule import ORC2PDataModule
    from wild_drive.training.evaluate import load_module

    discover(None)
    model = load_module(args.ckpt).model.eval()
    if not hasattr(model.obstacle_head, "role_logits"):
        raise SystemExit(f"{args.ckpt}: the model has no obstacle_head cells_roles to read")
    data = ORC2PDataModule(
        **OmegaConf.to_container(tiny_config(args.data_dir).data, resolve=True),
        seed=0,
        test_split=args.split,
        obstacle_location=True,
    )
    data.setup("test")
    counts = torch.zeros(len(ROLES), len(RANGES), len(ROLES), dtype=torch.long)  # [true role, range bin, answer]
    with torch.no_grad():
        for batch in data.test_dataloader():
            if "obstacle_roles" not in batch.extras:
                raise SystemExit(f"{args.data_dir}: its labels/ list no obstacles_ahead (a world written before them)")
            scene = model.encode(batch)
            answers = model.obstacle_head.role_logits(scene).argmax(-1)  # (B, N_l)
            roles = batch.extras["obstacle_roles"]  # (B, K, 3)
            index, on_grid = object_cells(roles, scene.point_cloud_range, scene.bev_cell, scene.lidar_grid)  # (B, K)
            code = roles[..., 2].long()
            answer = answers.gather(1, index)  # (B, K)
            distance = roles[..., :2].norm(dim=-1)  # (B, K) to the centre
            for r, (_, low, high) in enumerate(RANGES):
                keep = on_grid & (distance >= low) & (distance < high)
                counts[:, r].index_put_((code[keep], answer[keep]), torch.ones_like(code[keep]), accumulate=True)
    print(f"{args.split}: the head's answer at each listed obstacle's cell ({', '.join(ROLES)})")
    for role in range(1, len(ROLES)):
        for r, (name, low, high) in enumerate(RANGES):
            row = counts[role, r]
            if int(row.sum()):
                print(
                    f"  {ROLES[role]:8s} {name:4s} ({low:.0f}-{min(high, 40):.0f} m): {int(row.sum()):5d} -> "
                    + ", ".join(f"{ROLES[a]} {int(row[a])}" for a in range(len(ROLES)))
                )


if __name__ == "__main__":
    main()
