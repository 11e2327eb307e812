"""skysep and the BlueSky simulator (1.1.1): the plugin (:mod:`.plugin`, imported only inside
BlueSky), its BlueSky-free resolver (:mod:`.controller`), the flights of skysep scenario sets in
BlueSky (:mod:`.fly`), and :func:`install_plugin`, which puts the plugin file where BlueSky finds it."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

PLUGIN_FILE = "skysep_plugin.py"
"""Name of the plugin file in BlueSky's ``plugins`` folder (BlueSky imports it as ``bluesky.plugins.skysep_plugin``)."""


def default_workdir() -> Path:
    """BlueSky's working folder when it runs as a pip package: ``~/bluesky`` (it creates it on first start)."""
    return Path.home() / "bluesky"


def install_plugin(workdir: str | Path | None = None) -> Path:
    """Write the plugin file into ``<workdir>/plugins/`` (atomically, honouring the umask); returns its path."""
    from skysep.files import write_text

    folder = Path(workdir) if workdir is not None else default_workdir()
    source = resources.files("skysep.interop.bluesky").joinpath("plugin_file.py").read_text(encoding="utf-8")
    (folder / "plugins").mkdir(parents=True, exist_ok=True)
    return write_text(source, folder / "plugins" / PLUGIN_FILE)
