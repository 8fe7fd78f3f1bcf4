"""Hydra search-path plugin: makes dynamlac-torch's presets (``trainers``, ``envs``) visible to
any Hydra app in this environment (``--info searchpath`` lists ``pkg://dynamlac_torch.conf``)."""

from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin


class DynamlacTorchSearchPathPlugin(SearchPathPlugin):
    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        search_path.append(provider="dynamlac_torch", path="pkg://dynamlac_torch.conf")
