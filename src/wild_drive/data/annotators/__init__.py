"""Built-in annotators components. ``BUILTIN_MODULES`` lists the modules that register them (imported by discovery)."""

BUILTIN_MODULES: tuple[str, ...] = (
    "wild_drive.data.annotators.oracle",
    "wild_drive.data.annotators.scene_text",
    "wild_drive.data.annotators.auto",
    "wild_drive.data.annotators.vlm",
)
