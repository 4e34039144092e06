"""Built-in corruptions components. ``BUILTIN_MODULES`` lists the modules that register them (imported by discovery)."""

BUILTIN_MODULES: tuple[str, ...] = (
    "wild_drive.data.corruptions.camera",
    "wild_drive.data.corruptions.lidar",
)
