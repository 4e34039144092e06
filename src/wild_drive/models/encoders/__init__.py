"""Built-in encoders components. ``BUILTIN_MODULES`` lists the modules that register them (imported by discovery)."""

BUILTIN_MODULES: tuple[str, ...] = (
    "wild_drive.models.encoders.tiny_cnn",
    "wild_drive.models.encoders.dinov3",
    "wild_drive.models.encoders.voxelnet",
    "wild_drive.models.encoders.voxelnet_3d",
)
