"""Built-in bridges components. ``BUILTIN_MODULES`` lists the modules that register them (imported by discovery)."""

BUILTIN_MODULES: tuple[str, ...] = (
    "wild_drive.models.bridges.mlp",
    "wild_drive.models.bridges.qformer",
    "wild_drive.models.bridges.moroformer",
)
