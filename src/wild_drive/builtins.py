"""The built-in component modules, listed explicitly (timm style, no package scanning).

Each component package declares ``BUILTIN_MODULES`` (a plain tuple of module names, no imports) in
its ``__init__.py``; ``wild_drive.plugins.discover`` imports each of those modules the first time a
registry is queried, and each module registers its entries.
"""

import importlib

from wild_drive.plugins import register_builtin_module

COMPONENT_PACKAGES = (
    "wild_drive.models.encoders",
    "wild_drive.models.bridges",
    "wild_drive.models.llm",
    "wild_drive.models.planners",
    "wild_drive.models.heads",
    "wild_drive.data.corruptions",
    "wild_drive.data.annotators",
)

for _package in COMPONENT_PACKAGES:
    for _module in importlib.import_module(_package).BUILTIN_MODULES:
        register_builtin_module(_module)
