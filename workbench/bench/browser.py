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


def measure_replan_latency(
    part_name: str, n: int = 20, slider: str = "theta_t", robot: bool = True, method: str | None = None
) -> dict[str, Any]:
    """Time from a slider change to the scene update sent, over ``n`` changes (median ms).

    Measures the geometry wave (the plan's scene and panel update); with ``robot`` the robot wave
    runs after each change as in the app, and its time (plan shown -> robot results shown) is
    reported on its own. Runs an app on a free port in-process with a raw websocket client
    attached (it counts the bytes the server sends per change, as on the wire: those of the
    geometry wave, and all of them). Each change is planned to completion (both waves) before the
    next, with distinct values so the pipeline cache does not hit the changed stage. ``slider`` is
    a control name (theta_t, width, depth, standoff, step); ``method`` a planner of the method
    control (default: the app's), chosen and planned before the changes. Returns median/p90/max
    ms (server side: change -> messages flushed), the median planning time, the median time until
    the websocket client received the geometry wave's last message, wire bytes, and the robot
    wave's median.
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
        if method is not None and method != app.controls.method.value:
            app.controls.method.value = method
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
            "method": str(app.controls.method.value),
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


def measure_page_ready(part_name: str = "airfoil", runs: int = 3, width: int = 1280, height: int = 800,
                       quiet_s: float = 0.3, timeout_s: float = 60.0, robot: bool = True,
                       cell=None) -> dict[str, Any]:  # fmt: skip
    """Seconds from opening the page to a ready page, in headless Chromium (Playwright, Debian's
    /usr/bin/chromium; WebGL through SwiftShader), the app already planned (robot wave included).

    Ready: our GUI shows (the plan panel's "scan length"), the websocket has been quiet for
    ``quiet_s`` (the scene, robot meshes included, received) and two animation frames have been
    drawn after that; the quiet wait itself is not counted. ``robot`` False: an app without the
    robot (what the page costs without it); ``cell`` another cell than the default. Reported: median / max of ``runs`` fresh pages (each a new browser context),
    when the GUI showed, when the first websocket frame came (the viser client loaded and
    connected), and the websocket bytes a page received. Raises RuntimeError when
    Playwright or Chromium is missing.
    """
    from pathlib import Path

    chromium = Path("/usr/bin/chromium")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        raise RuntimeError("the playwright package is missing (pip install playwright)") from exc
    if not chromium.exists():
        raise RuntimeError(f"{chromium} not found (apt-get install -y chromium)")
    app = WorkbenchApp(part_name, port=0, robot=robot, cell=cell)
    ready, gui, received, first = [], [], [], []
    try:
        app.wait_idle(120)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(chromium), headless=True,
                                        args=["--no-sandbox", "--disable-gpu", "--no-first-run"])  # fmt: skip
            try:
                for _ in range(runs):
                    context = browser.new_context(viewport={"width": width, "height": height})
                    page = context.new_page()
                    page.set_default_timeout(timeout_s * 1000)
                    frames: list[tuple[float, int]] = []

                    def on_ws(ws, frames=frames) -> None:
                        ws.on("framereceived", lambda payload: frames.append((time.perf_counter(), len(payload))))

                    page.on("websocket", on_ws)
                    t0 = time.perf_counter()
                    page.goto(app.url)
                    page.get_by_text("scan length").first.wait_for()
                    t_gui = time.perf_counter()
                    _quiet_wire(frames, quiet_s=quiet_s, timeout=timeout_s)
                    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
                    t_ready = time.perf_counter()
                    last = max(frames[-1][0] if frames else t0, t0)
                    ready.append(t_ready - t0 - quiet_s)  # the quiet wait itself is not page time
                    gui.append(t_gui - t0)
                    first.append(frames[0][0] - t0 if frames else float("nan"))
                    received.append(sum(b for t, b in frames if t <= last))
                    context.close()
            finally:
                browser.close()
    finally:
        app.stop()
    return {
        "part": part_name,
        "runs": runs,
        "median_ready_s": statistics.median(ready),
        "max_ready_s": max(ready),
        "median_gui_s": statistics.median(gui),
        "median_first_frame_s": statistics.median(first),
        "median_received_bytes": int(statistics.median(received)),
        "errors": list(app.errors),
    }
