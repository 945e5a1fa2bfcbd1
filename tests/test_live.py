"""``replicate run --live``: a WebSocket client on 127.0.0.1 receives the run's channels, with
the log's schemas, and their messages, while the log is written as without --live; without
the Foxglove SDK, one line names the extra."""

from __future__ import annotations

import asyncio
import json
import struct
import sys
import threading
from dataclasses import replace
from pathlib import Path

import pytest

from replicate.analysis import load_log
from replicate.cli import main
from replicate.experiments import resolve
from replicate.live import HOST, MISSING, LiveRecorder, LiveServer
from replicate.log import SERVO_SCHEMA
from replicate.runner import run

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

TIMEOUT_S = 60.0
SUBPROTOCOL = "foxglove.sdk.v1"  # the SDK's server speaks this one (Foxglove's app offers it)
MESSAGE_DATA = 1  # the opcode of a binary message frame: u8 op, u32 subscription, u64 time


async def _advertised(ws, topic: str) -> dict:
    """The advertisement of ``topic``, reading the server's text frames until it comes."""
    while True:
        frame = await ws.recv()
        if isinstance(frame, str):
            message = json.loads(frame)
            if message["op"] == "advertise":
                for channel in message["channels"]:
                    if channel["topic"] == topic:
                        return channel


async def _first_message(ws, subscription: int) -> dict:
    """The first message of ``subscription``, decoded."""
    while True:
        frame = await ws.recv()
        if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
            (sub,) = struct.unpack_from("<I", frame, 1)
            if sub == subscription:
                return json.loads(frame[13:])


async def _watch(
    port: int, started: threading.Event, received: threading.Event, runs: threading.Thread
) -> tuple:
    """Connect, then start the run; the /servo advertisement and one /servo message."""
    async with websockets.connect(f"ws://{HOST}:{port}", subprotocols=[SUBPROTOCOL]) as ws:
        started.set()
        channel = await _advertised(ws, "/servo")
        subscribe = {"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channel["id"]}]}
        await ws.send(json.dumps(subscribe))
        message = await _first_message(ws, 7)
        received.set()
        await asyncio.to_thread(runs.join, TIMEOUT_S)
        return channel, message


def test_live_run_serves_its_channels_and_still_logs(tmp_path: Path):
    server = LiveServer(0)
    log = tmp_path / "A2-sp.mcap"
    started, received = threading.Event(), threading.Event()
    # a run that lasts until the client has its message (never converging, 5000 steps at
    # most), then stops as interrupted: a loaded machine cannot make it end too soon
    exp = resolve("A2")
    exp = replace(exp, stop=replace(exp.stop, tolerance=1e-300))

    def run_when_watched() -> None:
        started.wait(TIMEOUT_S)

        def stop() -> str | None:
            return "the client has its message" if received.is_set() else None

        run(exp, "sp", log, recorder=lambda *a: LiveRecorder(*a, server=server), interrupted=stop)

    runs = threading.Thread(target=run_when_watched, daemon=True)
    runs.start()
    try:
        channel, message = asyncio.run(
            asyncio.wait_for(_watch(server.port, started, received, runs), TIMEOUT_S)
        )
    finally:
        server.stop()
    assert not runs.is_alive()
    assert (channel["encoding"], channel["schemaName"]) == ("json", "replicate.Servo")
    assert channel["schemaEncoding"] == "jsonschema"
    assert json.loads(channel["schema"]) == SERVO_SCHEMA
    assert {"t", "k", "s", "e", "v", "status"} <= message.keys()
    assert load_log(log).outcome == "interrupted"  # the log is written as without --live


def test_live_without_the_sdk_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "foxglove", None)  # import foxglove fails
    out = tmp_path / "A2.mcap"
    assert main(["run", "A2", "--features", "sp", "-q", "--live", "0", "-o", str(out)]) == 2
    assert capsys.readouterr().err.strip() == f"replicate: error: {MISSING}"
    assert not out.exists()
