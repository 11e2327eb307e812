"""Which optional extra provides which package, and the one line a command says when one is missing.

``pip install skysep`` is the core (detection, complexity tables, scenarios, BlueSky ``.scn``); the
RL half, the figures and the libraries' faces are extras (``pyproject.toml``). A command that
reaches a missing package stops with :func:`missing_extra_message`'s line instead of a traceback.
"""

from __future__ import annotations

import importlib.util

EXTRAS = {
    "torch": "rl",
    "gymnasium": "rl",
    "pettingzoo": "rl",
    "matplotlib": "report",
    "stable_baselines3": "sb3",
    "torchrl": "torchrl",
    "tensordict": "torchrl",
    "ray": "ray",
    "tree": "rllib",
    "tensorboard": "tensorboard",
    "tomli_w": "rl",
    "traffic": "traffic",
}
"""Top-level package -> the extra that installs it."""


def available(package: str) -> bool:
    """True when ``package`` (top-level name) can be imported here, without importing it."""
    try:
        return importlib.util.find_spec(package) is not None
    except (ImportError, ValueError):
        return False


def missing_extra_message(exc: ModuleNotFoundError, what: str) -> str | None:
    """One line naming the extra that would provide the package ``exc`` did not find, or None when
    it is not one of skysep's optional packages (a broken install: the caller re-raises)."""
    root = (exc.name or "").split(".")[0]
    extra = EXTRAS.get(root)
    if extra is None:
        return None
    return f"{what} needs the '{extra}' extra ({root} is not installed): pip install 'skysep[{extra}]'"
