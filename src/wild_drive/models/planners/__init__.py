"""Built-in planners components. ``BUILTIN_MODULES`` lists the modules that register them (imported by discovery)."""

BUILTIN_MODULES: tuple[str, ...] = (
    "wild_drive.models.planners.gru",
    "wild_drive.models.planners.mtp",
    "wild_drive.models.planners.covernet",
    "wild_drive.models.planners.multipath",
)
