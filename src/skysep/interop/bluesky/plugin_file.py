"""skysep in BlueSky: exact conflict detection and skysep's conflict resolvers.

  PLUGIN LOAD SKYSEP        (or enabled_plugins = ['datafeed', 'skysep'] in settings.cfg)
  CDMETHOD SKYSEP           skysep's exact state-based detection (ZONER / ZONEDH / DTLOOK apply)
  RESO SKYSEP               resolve with skysep: SKYSEPRESO dgn-uav-sides | maddpg-enroute | mvp | vo | policy.pt

This file is what ``skysep bluesky install`` writes into BlueSky's plugins folder; it holds no
logic (:mod:`skysep.interop.bluesky.plugin` does). When skysep cannot be imported in BlueSky's
Python, the plugin loads anyway, BlueSky runs on, and the console says why.
"""


def init_plugin():
    try:
        from skysep.interop.bluesky import plugin

        plugin.register()
    except Exception as exc:  # noqa: BLE001 -- skysep missing or broken must not stop BlueSky
        text = (
            f"SKYSEP plugin: skysep cannot be imported in this Python ({type(exc).__name__}: {exc}). "
            "Install it into BlueSky's environment: pip install skysep (CDMETHOD/RESO SKYSEP are not available)"
        )
        print(text, flush=True)
        try:
            from bluesky import stack

            stack.echo(text)
        except Exception:  # noqa: BLE001
            pass
    config = {"plugin_name": "SKYSEP", "plugin_type": "sim"}
    return config
