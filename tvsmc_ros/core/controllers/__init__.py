"""Tracking controllers: the paper's RTVSMC and ATVSMC, and the baselines.

Modes: ``rtvsmc``, ``atvsmc`` (the paper's laws), ``anftsmc`` (ref [24], eqs 78-82), ``aitsmc``
(ref [50], eqs 83-86) and ``ctpd`` (computed-torque PD, the everyday baseline).

``build_controller(mode, model, config)`` makes one by its mode name (the controller node's
``mode`` parameter); ``CONTROLLERS`` maps mode names to (controller class, config class).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from tvsmc_ros.core.config import ConfigError
from tvsmc_ros.core.controllers.aitsmc import AITSMC, AITSMCConfig
from tvsmc_ros.core.controllers.anftsmc import ANFTSMC, ANFTSMCConfig
from tvsmc_ros.core.controllers.base import Controller, ControllerOutput
from tvsmc_ros.core.controllers.ctpd import CTPD, CTPDConfig
from tvsmc_ros.core.controllers.tvsmc import ATVSMC, RTVSMC, TVSMCConfig
from tvsmc_ros.core.models import RobotModel

#: mode -> (controller class, called as ``cls(model, config)``; config class)
CONTROLLERS: dict[str, tuple[Callable[[RobotModel, Any], Controller], type[Any]]] = {
    "rtvsmc": (RTVSMC, TVSMCConfig),
    "atvsmc": (ATVSMC, TVSMCConfig),
    "anftsmc": (ANFTSMC, ANFTSMCConfig),
    "aitsmc": (AITSMC, AITSMCConfig),
    "ctpd": (CTPD, CTPDConfig),
}


def build_controller(
    mode: str, model: RobotModel, config: Mapping[str, Any] | Any | None = None
) -> Controller:
    """A controller of ``mode`` for ``model``; ``config`` is its config object or a mapping."""
    if mode not in CONTROLLERS:
        raise ConfigError("mode", mode, f"must be one of {', '.join(CONTROLLERS)}")
    cls, cfg_cls = CONTROLLERS[mode]
    if config is None:
        cfg = cfg_cls()
    elif isinstance(config, cfg_cls):
        cfg = config
    elif isinstance(config, Mapping):
        cfg = cfg_cls.from_mapping(config)
    else:
        raise ConfigError("config", config, f"must be a {cfg_cls.__name__} or a mapping")
    return cls(model, cfg)


__all__ = [
    "AITSMC",
    "ANFTSMC",
    "ATVSMC",
    "CTPD",
    "AITSMCConfig",
    "ANFTSMCConfig",
    "CONTROLLERS",
    "CTPDConfig",
    "Controller",
    "ControllerOutput",
    "RTVSMC",
    "TVSMCConfig",
    "build_controller",
]
