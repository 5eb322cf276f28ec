"""The nodes' console scripts handle the stop signals before they import the node's module."""

from __future__ import annotations

import signal
import types

import pytest

from balancing_ros.nodes import entry


@pytest.mark.parametrize("script", [entry.model_node, entry.optimizer_node, entry.recorder_node])
def test_the_stop_signals_are_handled_before_the_node_module_is_imported(
    monkeypatch: pytest.MonkeyPatch, script
) -> None:
    seen: dict[str, object] = {}

    def import_module(name: str) -> types.SimpleNamespace:
        seen["module"] = name
        seen["handlers"] = [signal.getsignal(s) for s in entry.STOP_SIGNALS]
        return types.SimpleNamespace(main=lambda: 0)

    saved = [signal.getsignal(s) for s in entry.STOP_SIGNALS]
    monkeypatch.setattr(entry.importlib, "import_module", import_module)
    try:
        assert script() == 0
    finally:
        for number, handler in zip(entry.STOP_SIGNALS, saved, strict=True):
            signal.signal(number, handler)
    assert str(seen["module"]).startswith("balancing_ros.nodes.")
    assert seen["handlers"] == [entry.stop_now] * len(entry.STOP_SIGNALS)
