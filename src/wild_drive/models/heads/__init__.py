"""Auxiliary heads on the tokens the LLM reads (registry kind ``slot_head``)."""

BUILTIN_MODULES = ("wild_drive.models.heads.attention_pool",)
