"""Physics, targeting, the task core and the Gymnasium shells of ascent-gym, by layer.

``physics`` (bodies, vehicles, orbits, dynamics), ``targeting`` (NASA TM-X-66180's finite-burn
targeter, dispersions, Monte Carlo), ``task`` (scenarios, codec, reward, episode rules and the
gymnasium-free :class:`~ascent_gym.envs.task.task.AscentTask`) and ``shells`` (``AscentEnv``,
``AscentVectorEnv``, registration).

Importing this package registers ``AscentEnv-v0`` with Gymnasium without importing Gymnasium
itself, so that ``import ascent_gym.envs.physics.dynamics`` loads neither gymnasium nor torch:
if gymnasium is already imported (``import gymnasium`` first, or ``gym.make("ascent_gym.envs:
AscentEnv-v0")``, which imports this package) the envs are registered now; otherwise they are
registered the moment gymnasium finishes importing, whoever imports it.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
from types import ModuleType
from typing import Any

ENV_ID = "AscentEnv-v0"
#: The registered step limit: every episode ends by itself within it at the default 1 s
#: interval (:func:`ascent_gym.envs.task.episode.step_limit_warning` names the limit needed
#: at finer intervals).
MAX_EPISODE_STEPS = 1500


def _register() -> None:
    from ascent_gym.envs.shells.registration import register_envs

    register_envs()


class _RegisterAfterGymnasium(importlib.abc.MetaPathFinder):
    """Finds nothing itself: wraps gymnasium's loader so that registration follows its import."""

    def find_spec(self, name: str, path: Any, target: ModuleType | None = None) -> Any:
        if name != "gymnasium":
            return None
        sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        loader = getattr(spec, "loader", None)
        if spec is None or loader is None or not hasattr(loader, "exec_module"):
            return spec
        run = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            run(module)
            _register()

        loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


if "gymnasium" in sys.modules:
    _register()
elif not any(isinstance(f, _RegisterAfterGymnasium) for f in sys.meta_path):
    sys.meta_path.insert(0, _RegisterAfterGymnasium())
