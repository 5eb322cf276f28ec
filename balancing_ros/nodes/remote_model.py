"""A model whose evaluations run on one or more model nodes over ``~/evaluate``.

The optimiser node hands this to ``minimize`` like any other model: each population is split
into contiguous chunks, one per live model node, sent concurrently and stitched back in order,
so the result is the same as local evaluation. A node that fails or does not answer within the
timeout is dropped and its chunk re-sent to the others; with none left the run fails.

Every model node must evaluate the run's model: with ``settings_hash`` (the hash of the run's
complete model fingerprint) given, a node whose ``~/describe`` reports another fails the run at
its start with ``ErrorCode.MODEL_MISMATCH`` and what differs; without it the first node's
description sets the hash. A reply evaluated with another model (the node's parameters or
input changed during the run) fails the run: "changed during the run", MODEL_MISMATCH too.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from balancing_interfaces.srv import DescribeModel, EvaluateDesigns
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.client import Client
from rclpy.node import Node

from balancing_ros.models.base import BalancingModel, Evaluation
from balancing_ros.nodes.conversions import float_array, to_numpy
from balancing_ros.nodes.qos import SERVICE_QOS
from balancing_ros.service.refusals import ErrorCode, Refused


class RemoteEvaluationError(Refused):
    """The model nodes cannot evaluate the run's model; ``code`` says why."""

    def __init__(self, message: str, code: ErrorCode = ErrorCode.RUN_FAILED) -> None:
        super().__init__(code, message)


def differences(expected: Mapping[str, object], described: Mapping[str, object]) -> str:
    """The fingerprint entries that differ: '"key": node's value (expected value)' as text."""
    keys = sorted(k for k in {*expected, *described} if expected.get(k) != described.get(k))
    return "; ".join(
        f"{json.dumps(k)}: {json.dumps(described.get(k))} ({json.dumps(expected.get(k))})"
        for k in keys
    )


def _wait(future: Any, timeout: float) -> bool:
    """Wait until an rclpy future is done (it is completed by the executor's threads)."""
    if future.done():
        return True
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    return done.wait(timeout) or future.done()


class RemoteModel(BalancingModel):
    """Evaluates on model nodes; metadata comes from the first node's ``~/describe``.

    The node that owns this must be spun by a multi-threaded executor while ``evaluate`` waits
    (it is called from a worker thread).
    """

    def __init__(
        self,
        node: Node,
        model_nodes: list[str],
        model_name: str,
        case_id: int,
        timeout: float = 10.0,
        settings_hash: str | None = None,
        fingerprint: Mapping[str, object] | None = None,
    ) -> None:
        """settings_hash: the hash every node must report (None: the first node's);
        fingerprint: the run's ``model_fingerprint``, to name what differs on a mismatch."""
        if not model_nodes:
            raise ValueError("remote evaluation needs at least one model node name")
        self.name = model_name
        self.case_id = case_id
        self.timeout = timeout
        self.settings_hash = settings_hash
        self.expected = dict(fingerprint or {})
        self._described: dict[str, object] = {}
        self._node = node
        group = ReentrantCallbackGroup()
        self._clients: dict[str, Client] = {}
        self._describers: dict[str, Client] = {}
        for name in model_nodes:
            base = name.rstrip("/")
            self._clients[name] = node.create_client(
                EvaluateDesigns, f"{base}/evaluate", callback_group=group, qos_profile=SERVICE_QOS
            )
            self._describers[name] = node.create_client(
                DescribeModel, f"{base}/describe", callback_group=group, qos_profile=SERVICE_QOS
            )
        self._live = list(model_nodes)
        self._describe()

    def close(self) -> None:
        """Destroy the service clients."""
        for client in [*self._clients.values(), *self._describers.values()]:
            self._node.destroy_client(client)
        self._clients.clear()
        self._describers.clear()

    def _describe(self) -> None:
        """Describe the model on every node; keep the nodes that answer with the run's settings."""
        deadline = time.monotonic() + self.timeout
        reasons = []
        described, first = None, ""
        for name in list(self._live):
            client = self._describers[name]
            if not client.wait_for_service(timeout_sec=max(0.0, deadline - time.monotonic())):
                reasons.append(f"{name}: no ~/describe service")
                self._live.remove(name)
                continue
            future = client.call_async(DescribeModel.Request(model=self.name, case_id=self.case_id))
            if not _wait(future, max(0.1, deadline - time.monotonic())):
                reasons.append(f"{name}: ~/describe timed out")
                self._live.remove(name)
                continue
            reply = future.result()
            if not reply.success:
                raise RemoteEvaluationError(
                    f"{name} cannot describe {self.name}: {reply.message}",
                    ErrorCode.MODEL_UNAVAILABLE,
                )
            self._check_description(name, reply)
            if described is None:
                described, first = reply, name
                self._adopt(reply)
            elif reply.settings_hash != described.settings_hash:
                raise RemoteEvaluationError(
                    f"model nodes disagree on the model {self.name}: {first} and {name} differ "
                    f"in {differences(_parsed(described.settings), _parsed(reply.settings))}",
                    ErrorCode.MODEL_MISMATCH,
                )
        if described is None:
            raise RemoteEvaluationError(
                f"no model node answered within {self.timeout} s ({'; '.join(reasons)})",
                ErrorCode.MODEL_UNAVAILABLE,
            )
        if self.settings_hash is None:
            self.settings_hash = described.settings_hash

    def _check_description(self, name: str, reply: DescribeModel.Response) -> None:
        m = len(reply.variable_names)
        lower = np.asarray(reply.lower_bounds, dtype=np.float64)
        upper = np.asarray(reply.upper_bounds, dtype=np.float64)
        if (
            m == 0
            or not reply.objective_names
            or len(reply.units) != m
            or lower.shape != (m,)
            or upper.shape != (m,)
            or not (np.isfinite(lower).all() and np.isfinite(upper).all())
            or np.any(lower > upper)
            or len(reply.fixed_parameter_names) != len(reply.fixed_parameter_values)
        ):
            raise RemoteEvaluationError(
                f"{name} described {self.name} inconsistently ({m} variables, "
                f"{len(reply.objective_names)} objectives, {lower.size} lower and {upper.size} "
                "upper bounds)",
                ErrorCode.MODEL_UNAVAILABLE,
            )
        if self.settings_hash is not None and reply.settings_hash != self.settings_hash:
            described = _parsed(reply.settings)
            what = differences(self.expected, described) if self.expected else reply.settings
            raise RemoteEvaluationError(
                f"{name} evaluates {self.name} with settings other than the run's (model hash "
                f"{reply.settings_hash or 'unknown'}, the run's {self.settings_hash}); the node "
                f"has (the run's in brackets) {what or 'unknown settings'}; set the same model "
                "parameters on both nodes",
                ErrorCode.MODEL_MISMATCH,
            )

    def _adopt(self, reply: DescribeModel.Response) -> None:
        self.variable_names = tuple(reply.variable_names)
        self.units = tuple(reply.units)
        self.objective_names = tuple(reply.objective_names)
        self.objective_units = tuple(reply.objective_units)
        self.load_names = tuple(reply.load_names)
        self.lower_bounds = np.asarray(reply.lower_bounds, dtype=np.float64)
        self.upper_bounds = np.asarray(reply.upper_bounds, dtype=np.float64)
        self._n_points = int(reply.n_points)
        self._fixed = dict(
            zip(reply.fixed_parameter_names, reply.fixed_parameter_values, strict=True)
        )
        self._described = _parsed(reply.settings)

    @property
    def n_points(self) -> int:
        return self._n_points

    def fixed_parameters(self) -> dict[str, float]:
        return dict(self._fixed)

    def fingerprint(self) -> dict[str, object]:
        """The fingerprint the model nodes described (their ``model_fingerprint``)."""
        return {k: v for k, v in self._described.items() if k not in ("model", "n_points")}

    def _evaluate(self, designs: np.ndarray, return_loads: bool) -> Evaluation:
        n = len(designs)
        objectives = np.empty((n, self.n_objectives))
        violations = np.empty(n)
        loads = np.empty((n, self.n_points, len(self.load_names))) if return_loads else None
        chunks = [rows for rows in np.array_split(np.arange(n), len(self._live)) if len(rows)]
        failures: list[str] = []
        while chunks:
            if not self._live:
                raise RemoteEvaluationError(
                    "remote evaluation failed on every model node: " + "; ".join(failures)
                )
            names = [self._live[i % len(self._live)] for i in range(len(chunks))]
            sent = [
                (name, rows, self._send(name, designs[rows], return_loads))
                for name, rows in zip(names, chunks, strict=True)
            ]
            chunks = []
            deadline = time.monotonic() + self.timeout
            for name, rows, future in sent:
                if not _wait(future, max(0.0, deadline - time.monotonic())):
                    future.cancel()
                    failures.append(f"{name} did not answer within {self.timeout} s")
                    if name in self._live:
                        self._live.remove(name)
                    chunks.append(rows)
                    continue
                reply = future.result()
                self._check_reply(name, reply, len(rows), loads is not None)
                objectives[rows] = to_numpy(reply.objectives).reshape(len(rows), -1)
                violations[rows] = to_numpy(reply.violations)
                if loads is not None:
                    loads[rows] = to_numpy(reply.loads).reshape(loads[rows].shape)
        return Evaluation(objectives, violations, loads)

    def _check_reply(
        self, name: str, reply: EvaluateDesigns.Response, n: int, with_loads: bool
    ) -> None:
        """Raise RemoteEvaluationError unless a reply holds n designs evaluated as described."""
        if not reply.success:
            raise RemoteEvaluationError(f"{name} refused the batch: {reply.message}")
        if self.settings_hash is not None and reply.settings_hash != self.settings_hash:
            raise RemoteEvaluationError(
                f"the model {self.name} on {name} changed during the run (its hash now "
                f"{reply.settings_hash or 'unknown'}, the run's {self.settings_hash}): the run "
                "stops rather than mix evaluations of two models",
                ErrorCode.MODEL_MISMATCH,
            )
        shape = (n, self.n_points, len(self.load_names))
        if (
            len(reply.objectives) != n * self.n_objectives
            or len(reply.violations) != n
            or (with_loads and len(reply.loads) != int(np.prod(shape)))
        ):
            raise RemoteEvaluationError(
                f"{name} answered {len(reply.objectives)} objectives, {len(reply.violations)} "
                f"violations and {len(reply.loads)} load values for {n} designs, not the "
                f"{n * self.n_objectives}, {n} and {int(np.prod(shape)) if with_loads else 0} "
                f"of {self.name} as described (loads {shape})"
            )

    def _send(self, name: str, designs: np.ndarray, return_loads: bool) -> Any:
        request = EvaluateDesigns.Request(
            model=self.name,
            case_id=self.case_id,
            n_variables=self.n_variables,
            designs=float_array(designs),
            return_loads=return_loads,
        )
        return self._clients[name].call_async(request)


def _parsed(settings: str) -> dict[str, object]:
    """A described model's settings JSON as a dict (empty when it is not a JSON object)."""
    try:
        parsed = json.loads(settings) if settings else {}
    except ValueError:
        return {}
    return parsed if isinstance(parsed, dict) else {}
