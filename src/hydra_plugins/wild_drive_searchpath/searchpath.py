"""Hydra search-path plugin: plugin folders' and plugin packages' ``conf/`` trees become selectable.

A plugin ``plugins/my_planner/conf/planner/my_planner.yaml`` is then usable as
``planner=my_planner`` without editing the project's ``conf/``. Discovery rules are those of
``wild_drive.plugins`` (``$WILD_DRIVE_PLUGINS`` or the checkout's ``plugins/`` and ``./plugins``).
"""

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin


class WildDriveSearchPathPlugin(SearchPathPlugin):
    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        from wild_drive.plugins import plugin_config_dirs

        for path in plugin_config_dirs():
            search_path.append(provider="wild-drive-plugin", path=path)
