"""Built-in llm components. ``BUILTIN_MODULES`` lists the modules that register them (imported by discovery)."""

BUILTIN_MODULES: tuple[str, ...] = ("wild_drive.models.llm.qwen_models",)
