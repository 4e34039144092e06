"""Auxiliary heads: caption slots from a token sequence (kind ``slot_head``), free space per encoder cell
(``freespace_head``), the obstacle's BEV cell (``obstacle_head``)."""

BUILTIN_MODULES = (
    "wild_drive.models.heads.attention_pool",
    "wild_drive.models.heads.lexical",
    "wild_drive.models.heads.freespace",
    "wild_drive.models.heads.obstacle",
)
