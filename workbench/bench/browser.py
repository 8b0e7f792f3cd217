"""The browser workbench's latency: slider change to scene update, in-process with a websocket
client counting the bytes on the wire (for ``workbench bench``)."""

from __future__ import annotations

import contextlib
import logging
import statistics
import threading
import time
from typing import Any

import numpy as np
import viser

from workbench.ui.app import WorkbenchApp
from workbench.ui.controls import SLIDERS

log = logging.getLogger("workbench.bench")


def measure_replan_latency(part_name: str, n: int = 20, slider: str = "theta_t", robot: bool = True) -> dict[str, Any]:
    """Time from a slider change to the scene update sent, over ``n`` changes (median ms).

    Measures the geometry wave (the plan's scene and panel update); with ``robot`` the robot wave
    runs after each change as in the app, and its time (plan shown -> robot results shown) is
    reported on its own. Runs an app on a free port in-process with a raw websocket client
    attached (it counts the bytes the server sends per change, as on the wire: those of the
    geometry wave, and all of them). Each change is planned to completion (both waves) before the
    next, with distinct values so the pipeline cache does not hit the changed stage. ``slider`` is
    a control name (theta_t, width, depth, standoff, step). Returns median/p90/max ms (server side:
    change -> messages flushed), the median planning time, the median time until the websocket
    client received the geometry wave's last message, wire bytes, and the robot wave's median.
    """
    spec = {s.control: s for s in SLIDERS.values()}
    if slider not in spec:
        raise ValueError(f"slider must be one of {', '.join(spec)}")
    app = WorkbenchApp(part_name, port=0, robot=robot)
    frames: list[tuple[float, int]] = []
    stop = threading.Event()
    reader: threading.Thread | None = None
    ws = None
    try:
        try:
            from websockets.sync.client import connect

            ws = connect(f"ws://127.0.0.1:{app.port}", subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
                         max_size=None, open_timeout=10)

            def read() -> None:
                while not stop.is_set():
                    try:
                        msg = ws.recv(timeout=0.2)
                    except TimeoutError:
                        continue
                    except Exception:
                        return
                    frames.append((time.perf_counter(), len(msg)))

            reader = threading.Thread(target=read, daemon=True)
            reader.start()
        except Exception as exc:  # measuring bytes is optional
            log.warning("no websocket client for byte counts: %s", exc)
        app.wait_idle(120)
        _quiet_wire(frames)
        initial_bytes = sum(b for _, b in frames)
        hi, step = spec[slider].hi, spec[slider].step
        handle = getattr(app.controls, slider)
        start_value = float(handle.value)
        values = [start_value + step * (k + 1) if start_value + step * (k + 1) <= hi else start_value - step * (k + 1)
                  for k in range(n)]
        latencies, plan_ms, received_ms, wire, wire_all, robot_ms = [], [], [], [], [], []
        for v in values:
            first = len(frames)
            t0 = time.perf_counter()
            handle.value = round(v, 6)
            app.wait_idle(120)
            gen = app.plan_generation
            sent = app.publish_times.get(gen)
            if sent is None or sent < t0:
                continue  # refused parameters: no scene update
            latencies.append((sent - t0) * 1000.0)
            plan_ms.append(app.plan.timings_ms["total"] if app.plan else float("nan"))
            robot_at = app.robot_times.get(gen)
            if robot_at is not None:
                robot_ms.append((robot_at[2] - sent) * 1000.0)
            _quiet_wire(frames)
            new = frames[first:]
            geometry = [f for f in new if robot_at is None or f[0] < robot_at[1]]
            if geometry:
                received_ms.append((geometry[-1][0] - t0) * 1000.0)
                wire.append(sum(b for _, b in geometry))
                wire_all.append(sum(b for _, b in new))
        result: dict[str, Any] = {
            "part": part_name,
            "slider": slider,
            "n": len(latencies),
            "median_ms": statistics.median(latencies) if latencies else None,
            "p90_ms": float(np.percentile(latencies, 90)) if latencies else None,
            "max_ms": max(latencies) if latencies else None,
            "median_plan_ms": statistics.median(plan_ms) if plan_ms else None,
            "median_received_ms": statistics.median(received_ms) if received_ms else None,
            "median_wire_bytes": int(statistics.median(wire)) if wire else None,
            "median_wire_bytes_with_robot": int(statistics.median(wire_all)) if wire_all else None,
            "median_robot_wave_ms": statistics.median(robot_ms) if robot_ms else None,
            "initial_wire_bytes": initial_bytes if ws is not None else None,
            "errors": list(app.errors),
        }
        return result
    finally:
        stop.set()
        if ws is not None:
            with contextlib.suppress(Exception):
                ws.close()
        if reader is not None:
            reader.join(2.0)
        app.stop()


def _quiet_wire(frames: list[tuple[float, int]], quiet_s: float = 0.15, timeout: float = 5.0) -> None:
    """Wait until no websocket frame has arrived for ``quiet_s`` (counted from the call at the
    earliest: frames the server has just flushed may still be in flight)."""
    start = time.perf_counter()
    deadline = start + timeout
    while time.perf_counter() < deadline:
        last = max(frames[-1][0] if frames else 0.0, start)
        if time.perf_counter() - last >= quiet_s:
            return
        time.sleep(0.02)
