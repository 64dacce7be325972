"""Test-side ROS helpers: a collector node spun in the test process, parameter service calls.

Everything here talks to the real node processes over DDS; nothing is mocked.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue, SetParametersResult
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters, SetParametersAtomically
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from tvsmc_ros.graph import Graph, write_params
from tvsmc_ros.nodes.common import STREAM_QOS, make_executor, time_to_ns
from tvsmc_ros.nodes.messages import read_diagnostics


@dataclass
class Collected:
    """JointStates and diagnostics received, by stamp [ns] (first arrival kept)."""

    states: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)
    diags: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)
    diag_modes: dict[int, str] = field(default_factory=dict)


WARMUP_PARAMETER = "test_probe_warmup_not_declared"
"""A parameter no node declares: setting it is refused before any callback of the node."""


def harmless_request(srv_type: Any) -> Any | None:
    """A request to a service of ``srv_type`` that changes nothing on the node, or None.

    The parameter services: a get of no names, a list, or a set of :data:`WARMUP_PARAMETER`,
    which rclpy refuses as undeclared before it calls the node's parameter callbacks.
    Other services (Trigger) have no such request.
    """
    if srv_type is GetParameters:
        return GetParameters.Request(names=[])
    if srv_type is ListParameters:
        return ListParameters.Request()
    if srv_type in (SetParameters, SetParametersAtomically):
        return srv_type.Request(parameters=[parameter_msg(WARMUP_PARAMETER, True)])
    return None


class Probe:
    """A test-side node: collects /joint_states and /tvsmc/diagnostics, calls services."""

    def __init__(self, name: str = "test_probe", states: bool = True) -> None:
        self.node: Node = rclpy.create_node(name)
        self.data = Collected()
        self.executor = make_executor()
        self.executor.add_node(self.node)
        if states:
            self.node.create_subscription(JointState, "/joint_states", self._on_state, STREAM_QOS)
        self.node.create_subscription(
            Float64MultiArray, "/tvsmc/diagnostics", self._on_diag, STREAM_QOS
        )
        self._clients: dict[str, Any] = {}

    def _on_state(self, msg: JointState) -> None:
        t = time_to_ns(msg.header.stamp)
        self.data.states.setdefault(
            t, (np.array(msg.position), np.array(msg.velocity), np.array(msg.effort))
        )

    def _on_diag(self, msg: Float64MultiArray) -> None:
        t, rows = read_diagnostics(msg)
        self.data.diags.setdefault(t, rows)
        for dim in msg.layout.dim[3:]:
            if dim.label.startswith("controller="):
                self.data.diag_modes.setdefault(t, dim.label.split("=", 1)[1])

    def spin_until(self, cond: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``cond()`` or ``timeout`` [s]; returns cond()."""
        end = time.monotonic() + timeout
        while not cond() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)
        return cond()

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 10.0) -> Any:
        """Call service ``name`` and return its response (fails the test on timeout).

        One client per service, kept for the probe's life and warmed up before its first
        request (:meth:`_client`): a fresh client's first response can be lost (D25).
        """
        client = self._client(srv_type, name, timeout)
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), f"{name} did not answer"
        return future.result()

    def _client(self, srv_type: Any, name: str, timeout: float) -> Any:
        """The probe's client of ``name``; a new one is first sent a request without side
        effects (:func:`harmless_request`), again every second, until one is answered, so
        both directions are matched before a request that counts (D25: the service
        answered a fresh client before it had matched the client's response reader, and
        the answer was lost)."""
        client = self._clients.get(name)
        if client is not None:
            return client
        client = self.node.create_client(srv_type, name)
        assert self.spin_until(client.service_is_ready, timeout), f"{name} not available"
        warmup = harmless_request(srv_type)
        deadline = time.monotonic() + timeout
        while warmup is not None:
            future = client.call_async(warmup)
            if self.spin_until(future.done, 1.0):
                break
            assert time.monotonic() < deadline, f"{name} answered no harmless request"
        self._clients[name] = client
        return client

    def set_parameters(
        self, node: str, params: dict[str, Any], atomic: bool = False
    ) -> list[SetParametersResult]:
        """Set parameters through ``/<node>/set_parameters[_atomically]`` (like ros2 param set)."""
        msgs = [parameter_msg(k, v) for k, v in params.items()]
        if atomic:
            req = SetParametersAtomically.Request(parameters=msgs)
            return [
                self.call(SetParametersAtomically, f"/{node}/set_parameters_atomically", req).result
            ]
        req = SetParameters.Request(parameters=msgs)
        return list(self.call(SetParameters, f"/{node}/set_parameters", req).results)

    def get_parameters(self, node: str, names: Sequence[str]) -> dict[str, Any]:
        """Current values through ``/<node>/get_parameters``."""
        resp = self.call(
            GetParameters, f"/{node}/get_parameters", GetParameters.Request(names=list(names))
        )
        return {n: parameter_value(v) for n, v in zip(names, resp.values, strict=True)}

    def list_parameters(self, node: str) -> list[str]:
        """Declared parameter names through ``/<node>/list_parameters``."""
        resp = self.call(ListParameters, f"/{node}/list_parameters", ListParameters.Request())
        return list(resp.result.names)

    def close(self) -> None:
        for client in self._clients.values():
            self.node.destroy_client(client)
        self._clients.clear()
        self.executor.remove_node(self.node)
        self.node.destroy_node()


def parameter_msg(name: str, value: Any) -> ParameterMsg:
    """An rcl_interfaces/Parameter of the Python ``value``'s natural ROS type."""
    v = ParameterValue()
    if isinstance(value, bool):
        v.type, v.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        v.type, v.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, str):
        v.type, v.string_value = ParameterType.PARAMETER_STRING, value
    elif isinstance(value, list) and all(isinstance(x, float) for x in value):
        v.type, v.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, value
    elif isinstance(value, list) and all(isinstance(x, str) for x in value):
        v.type, v.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, value
    else:
        raise TypeError(f"no ROS parameter type for {value!r}")
    return ParameterMsg(name=name, value=v)


def parameter_value(v: ParameterValue) -> Any:
    """The Python value of an rcl_interfaces/ParameterValue."""
    return {
        ParameterType.PARAMETER_BOOL: lambda: v.bool_value,
        ParameterType.PARAMETER_INTEGER: lambda: v.integer_value,
        ParameterType.PARAMETER_DOUBLE: lambda: v.double_value,
        ParameterType.PARAMETER_STRING: lambda: v.string_value,
        ParameterType.PARAMETER_DOUBLE_ARRAY: lambda: list(v.double_array_value),
        ParameterType.PARAMETER_STRING_ARRAY: lambda: list(v.string_array_value),
        ParameterType.PARAMETER_INTEGER_ARRAY: lambda: list(v.integer_array_value),
        ParameterType.PARAMETER_BOOL_ARRAY: lambda: list(v.bool_array_value),
        ParameterType.PARAMETER_NOT_SET: lambda: None,
    }[v.type]()


def start_graph(
    tmp: Path,
    env: dict[str, str],
    overrides: dict[str, dict[str, Any]],
    nodes: Sequence[str] = ("plant", "trajectory", "controller"),
) -> Graph:
    """Write a params file with ``overrides`` under ``tmp`` and start the node processes."""
    params = write_params(tmp / "params.yaml", overrides)
    return Graph(params, env=env, nodes=nodes, log_dir=tmp / "logs").start()


def per_thread(pid: int, read: Callable[[int], Any]) -> list[Any]:
    """``read(tid)`` for every thread of process ``pid`` (``/proc/<pid>/task``), skipping a
    thread that ends meanwhile."""
    out = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        with contextlib.suppress(ProcessLookupError):
            out.append(read(int(tid)))
    return out


def logs(graph: Graph) -> str:
    """All node logs, for assertion messages."""
    return "\n".join(f"--- {n}\n{graph.log(n)[-3000:]}" for n in graph.nodes)
