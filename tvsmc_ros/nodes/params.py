"""ROS parameters <-> core configuration: declaration from dataclass metadata, validation.

Every field of a controller config dataclass (e.g. :class:`TVSMCConfig`) becomes a ROS
parameter of the same name whose :class:`ParameterDescriptor` is built from the field metadata
(description with the unit, ``FloatingPointRange`` where min or max exist). Validation builds
the whole config object, so a set of values that is invalid as a set is refused, with the
:class:`ConfigError` message (field, value and rule) as the reason.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, Field, fields
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from tvsmc_ros.core.config import ConfigError, integer_in, one_of
from tvsmc_ros.core.controllers import CONTROLLERS, TVSMCConfig

#: Controller modes the node accepts -> their config dataclass (the core registry, so a mode
#: added to ``CONTROLLERS`` is available on the ROS side without edits here).
MODES: dict[str, type[Any]] = {mode: cfg_cls for mode, (_, cfg_cls) in CONTROLLERS.items()}

_TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: "bool",
    ParameterType.PARAMETER_INTEGER: "integer",
    ParameterType.PARAMETER_DOUBLE: "double",
    ParameterType.PARAMETER_STRING: "string",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double array",
    ParameterType.PARAMETER_STRING_ARRAY: "string array",
}


def _default(f: Field[Any]) -> Any:
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    raise ConfigError(f.name, None, "config field has no default")


def ros_value(value: Any) -> Any:
    """A config value as a ROS parameter value (tuples become lists of float)."""
    if isinstance(value, tuple | list):
        return [float(v) for v in value]
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def config_value(value: Any) -> Any:
    """A ROS parameter value as a config value (arrays become tuples)."""
    if isinstance(value, list | tuple) or hasattr(value, "tolist"):
        return tuple(value.tolist() if hasattr(value, "tolist") else value)
    return value


def field_descriptor(f: Field[Any], *, read_only: bool = False) -> ParameterDescriptor:
    """The ParameterDescriptor of one config field, from its metadata."""
    meta = f.metadata
    unit = meta.get("unit", "")
    text = meta.get("description", f.name) + (f" [{unit}]" if unit else "")
    default = _default(f)
    desc = ParameterDescriptor(name=f.name, description=text, read_only=read_only)
    if isinstance(default, str):
        desc.type = ParameterType.PARAMETER_STRING
    elif isinstance(default, tuple | list):
        desc.type = ParameterType.PARAMETER_DOUBLE_ARRAY
    else:
        desc.type = ParameterType.PARAMETER_DOUBLE
    lo, hi = meta.get("min"), meta.get("max")
    if desc.type == ParameterType.PARAMETER_DOUBLE and (lo is not None or hi is not None):
        desc.floating_point_range = [
            FloatingPointRange(
                from_value=-math.inf if lo is None else float(lo),
                to_value=math.inf if hi is None else float(hi),
                step=0.0,
            )
        ]
        bounds = f"range [{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
        desc.additional_constraints = f"{bounds}; the full rule is checked on set"
    return desc


def config_prefix(cfg_cls: type[Any]) -> str:
    """Parameter-name prefix of a config class's fields.

    The paper's :class:`TVSMCConfig` (modes rtvsmc, atvsmc) uses the bare field names (``tf``,
    ``K``, ...); every other law's fields live under its mode name (``ctpd.Kp``,
    ``anftsmc.saturation``), so laws whose fields share a name but not a meaning or a default
    never share a parameter.
    """
    if cfg_cls is TVSMCConfig:
        return ""
    owner = next(mode for mode, cls in MODES.items() if cls is cfg_cls)
    return f"{owner}."


def config_parameters() -> dict[str, tuple[type[Any], Field[Any]]]:
    """Full parameter name -> (config class, field) for every registered mode."""
    out: dict[str, tuple[type[Any], Field[Any]]] = {}
    for cfg_cls in dict.fromkeys(MODES.values()):
        prefix = config_prefix(cfg_cls)
        for f in fields(cfg_cls):
            out[prefix + f.name] = (cfg_cls, f)
    return out


def declare_config(node: Node) -> dict[str, Any]:
    """Declare one parameter per config field; returns name -> current value (config form)."""
    values: dict[str, Any] = {}
    for name, (_, f) in config_parameters().items():
        desc = field_descriptor(f)
        desc.name = name
        p = node.declare_parameter(name, ros_value(_default(f)), desc)
        values[name] = config_value(p.value)
    return values


def default_config_parameters() -> dict[str, Any]:
    """Full parameter name -> default value (ROS form), e.g. to write a parameters file."""
    return {name: ros_value(_default(f)) for name, (_, f) in config_parameters().items()}


def build_config(mode: str, values: Mapping[str, Any]) -> Any:
    """The config object of ``mode`` from parameter values (full names); raises ConfigError."""
    if mode not in MODES:
        raise ConfigError("mode", mode, f"must be one of {', '.join(MODES)}")
    cfg_cls = MODES[mode]
    prefix = config_prefix(cfg_cls)
    own = {f.name: values[prefix + f.name] for f in fields(cfg_cls) if prefix + f.name in values}
    try:
        return cfg_cls.from_mapping(own)
    except ConfigError as exc:
        if prefix and not exc.field.startswith(prefix):
            raise ConfigError(prefix + exc.field, exc.value, exc.rule) from None
        raise


def declare(
    node: Node,
    name: str,
    default: Any,
    description: str,
    *,
    read_only: bool = True,
    extra: str = "",
) -> Any:
    """Declare a plain parameter (read-only by default: structural, fixed at startup)."""
    desc = ParameterDescriptor(
        name=name, description=description, read_only=read_only, additional_constraints=extra
    )
    return config_value(node.declare_parameter(name, default, desc).value)


#: Default ``realtime_priority``: ros2_control's controller manager asks for SCHED_FIFO 50 for
#: its update loop by default (``thread_priority``) and goes on at normal priority, with a
#: warning, where it is refused; so do the plant and the controller. Measured on 2 cores with
#: the recorder on (a 5 s ``tvsmc run --realtime``): 99.1-99.2 % of the periods on time at
#: priority 10, 60-66 % at normal priority (docs/ARCHITECTURE.md, session 11).
REALTIME_PRIORITY_DEFAULT = 50

#: The recorder's ``realtime_priority`` in a realtime ``tvsmc run`` (its node default is 0):
#: below the control loop's, so it never delays a state or a command, and above the normal
#: tasks, so that its receive times (the bag's log times) stay close to the arrivals. Measured
#: (``bench/soak.py --minutes 1``, one run each): the commands' receive latency in the bag p99
#: 4.9 ms with the recorder at 10, 22.5 ms at normal priority beside a graph at 50.
RECORDER_REALTIME_PRIORITY = 10


def declare_realtime_priority(
    node: Node, default: int = REALTIME_PRIORITY_DEFAULT, when: str = "realtime"
) -> int:
    """The read-only ``realtime_priority`` parameter: SCHED_FIFO priority 1-99 of every
    thread of the node's process (``when``: in which mode), 0 for normal scheduling
    (:func:`tvsmc_ros.nodes.realtime.process_realtime_scheduling`); default ``default``."""
    priority = declare(
        node,
        "realtime_priority",
        default,
        f"{when}: SCHED_FIFO priority of every thread of this process, the middleware's "
        "included, 1-99 (0: normal scheduling; refused without CAP_SYS_NICE or an rtprio "
        "limit, with a warning)",
    )
    return integer_in("realtime_priority", priority, 0, 99)


#: The nodes' ``time_mode`` values (ARCHITECTURE.md, "Time modes").
TIME_MODES = ("lockstep", "realtime")


def declare_time_mode(node: Node) -> str:
    """The read-only ``time_mode`` parameter, one of :data:`TIME_MODES`; refuses
    ``use_sim_time`` with ``realtime`` (raises ConfigError).

    Realtime stamps, deadlines and staleness tests are system time; with sim time and nobody
    publishing /clock the node clock stays at 0, and every stamp looks minutes ahead of it.
    """
    mode = str(declare(node, "time_mode", "lockstep", "lockstep or realtime"))
    one_of("time_mode", mode, TIME_MODES)
    sim = bool(node.get_parameter("use_sim_time").value)
    if mode == "realtime" and sim:
        raise ConfigError(
            "use_sim_time", True, "must be false with time_mode realtime (system clock)"
        )
    node.add_on_set_parameters_callback(lambda params: _keep_use_sim_time(params, sim))
    return mode


def _keep_use_sim_time(params: Sequence[Parameter], sim: bool) -> SetParametersResult:
    """Refuse a runtime change of ``use_sim_time``: the clock a node follows is chosen with its
    ``time_mode`` at startup (a lockstep trajectory node follows /clock through its node clock;
    the plant sets its own). rclpy's TimeSource would otherwise switch the clock mid-run."""
    for p in params:
        if p.name == "use_sim_time" and p.value != sim:
            return SetParametersResult(
                successful=False,
                reason=f"use_sim_time: {p.value!r} refused: fixed at startup with time_mode "
                f"(stays {sim})",
            )
    return SetParametersResult(successful=True)


def values_of(params: Sequence[Parameter]) -> dict[str, Any]:
    """name -> value (config form) of a list of rclpy Parameters."""
    return {p.name: config_value(p.value) for p in params}


def type_name(ptype: int) -> str:
    """Readable name of a ParameterType constant."""
    return _TYPE_NAMES.get(ptype, str(ptype))
