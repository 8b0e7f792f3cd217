"""Who may change the plan: every tab (shared mode, the default) or one presenter (``--present``).

viser's GUI and scene are global on a server: every tab shows the same controls, and a change in
one tab acts in all. That is the shared mode; the page says so in its "Sharing" folder.

In presenter mode one client is the presenter (the first to connect, or whoever enters the key
printed at start); every other tab follows read-only: its inputs are shown disabled, and the
server drops what it sends anyway (GUI changes, clicks, uploads, scene clicks) and puts the
sender's control back to the shared value. Cameras are per tab, so a follower still moves its
own. The gate sits on the server's incoming-message dispatch, ahead of the GUI handlers, so no
callback of the app sees a follower's change.
"""

from __future__ import annotations

import dataclasses
import logging
import secrets
import threading
from typing import Any

import viser
from viser import _messages

from workbench.ui.controls import Controls

log = logging.getLogger("workbench.ui")

#: Client -> server messages that change the shared state (the rest: camera, viewport, acks).
CONTROL_MESSAGES: tuple[type, ...] = (
    _messages.GuiUpdateMessage, _messages.GuiButtonHoldMessage, _messages.GuiFormSubmitMessage,
    _messages.FileTransferStartUpload, _messages.FileTransferPart, _messages.SceneNodeClickMessage,
    _messages.ScenePointerMessage, _messages.TransformControlsUpdateMessage, _messages.CommandTriggerMessage,
)
SHARED_TEXT = (
    "**Shared session.** Every tab open on this address shows and changes the *same* plan: a slider, "
    "Accept or Play in one tab acts in all. For a meeting, start the server with "
    "`workbench serve --present`: one presenter controls, the other tabs follow read-only."
)
FOLLOWER_TEXT = (
    "**Following the presenter.** The controls are read-only in this tab and follow the presenter's "
    "changes; you can still turn and zoom your own view. To take over, enter the presenter key."
)
PRESENTER_TEXT = "**You are the presenter.** Other tabs follow your changes read-only."
#: How often the followers' disabled controls are re-checked (s): the presenter's tab re-enables
#: buttons (accept, export) for everyone.
RECHECK_S = 0.3


def _inputs(controls: Controls) -> list[Any]:
    """The handles of ``controls`` that take input (they have a ``disabled`` property)."""
    out = []
    for f in dataclasses.fields(controls):
        h = getattr(controls, f.name)
        if hasattr(h, "_impl") and hasattr(h, "disabled"):
            out.append(h)
    return out


class SharedRoles:
    """The shared mode: every tab controls; the page's "Sharing" folder says so."""

    key = None

    def __init__(self, server: viser.ViserServer) -> None:
        with server.gui.add_folder("Sharing", expand_by_default=False):
            self.notice = server.gui.add_markdown(SHARED_TEXT)

    def is_presenter(self, client_id: int) -> bool:
        """Every tab may change the plan."""
        return True

    def stop(self) -> None:
        """Nothing runs."""


def install_roles(server: viser.ViserServer, controls: Controls, present: bool,
                  key: str | None = None) -> SharedRoles | PresenterRoles:
    """Presenter mode (``present``, with ``key`` or a random one) or the shared mode's notice."""
    return PresenterRoles(server, controls, key) if present else SharedRoles(server)


class PresenterRoles:
    """Presenter mode on ``server`` for the app's ``controls``; ``key`` (printed at start) claims
    the presenter role from any tab. ``presenter_id`` is the presenter's client id (None: nobody
    yet: the next tab to connect becomes it). ``refused`` counts the follower messages dropped."""

    def __init__(self, server: viser.ViserServer, controls: Controls, key: str | None = None) -> None:
        self.server = server
        self.controls = controls
        self.key = key or secrets.token_hex(3)
        self.presenter_id: int | None = None
        self.refused = 0
        self._inputs = _inputs(controls)
        self._by_uuid = {h._impl.uuid: h for h in self._inputs}
        self._lock = threading.Lock()
        self._panels: dict[int, tuple[Any, Any]] = {}  # client id -> (markdown, key field) of its own GUI
        self._enabled_seen: dict[str, bool] = {}
        self._stop = threading.Event()
        ws = server._websock_server  # viser 1.1: the dispatch of incoming messages (private)
        self._dispatch = ws._handle_incoming_message
        ws._handle_incoming_message = self._gated
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)
        self._thread = threading.Thread(target=self._recheck, name="workbench-roles", daemon=True)
        self._thread.start()

    # -- roles

    def is_presenter(self, client_id: int) -> bool:
        """True for the presenter's tab."""
        return client_id == self.presenter_id

    def _on_connect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            if self.presenter_id is None:
                self.presenter_id = client.client_id
        with client.gui.add_folder("Presenter mode", order=-1.0):
            text = client.gui.add_markdown("")
            field = client.gui.add_text("Presenter key", "", hint="printed by the server at start")
        self._panels[client.client_id] = (text, field)
        field.on_update(lambda e, c=client: self._claim(c, str(field.value)))
        self._render(client)

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        self._panels.pop(client.client_id, None)
        with self._lock:
            if self.presenter_id == client.client_id:
                self.presenter_id = None  # the next tab to connect, or the key, takes over

    def _claim(self, client: viser.ClientHandle, key: str) -> None:
        if key.strip() != self.key:
            if key.strip():
                client.add_notification("Wrong key", "That is not the presenter key printed by the server.",
                                        color="red", auto_close_seconds=4.0)
            return
        with self._lock:
            old, self.presenter_id = self.presenter_id, client.client_id
        for c in self.server.get_clients().values():
            if c.client_id in (old, client.client_id):
                self._render(c)

    def _render(self, client: viser.ClientHandle) -> None:
        """The client's own panel text and its controls' enabled state for its role."""
        panel = self._panels.get(client.client_id)
        presenter = self.is_presenter(client.client_id)
        if panel is not None:
            panel[0].content = PRESENTER_TEXT if presenter else FOLLOWER_TEXT
            panel[1].visible = not presenter
        for h in self._inputs:
            disabled = bool(h.disabled) or not presenter
            self._send(client, h, {"disabled": disabled})

    # -- the gate

    async def _gated(self, client_id: int, message: Any) -> None:
        # A tab's own GUI (the key field) is dispatched by its connection, not here: it still works.
        if isinstance(message, CONTROL_MESSAGES) and not self.is_presenter(client_id):
            self.refused += 1
            self._revert(client_id, message)
            return
        await self._dispatch(client_id, message)

    def _revert(self, client_id: int, message: Any) -> None:
        """Put a follower's changed control back to the shared value (its tab only)."""
        h = self._by_uuid.get(getattr(message, "uuid", None))
        client = self.server.get_clients().get(client_id)
        if h is None or client is None or not isinstance(message, _messages.GuiUpdateMessage):
            return
        self._send(client, h, {k: getattr(h, k) for k in message.updates if hasattr(h, k)})

    @staticmethod
    def _send(client: viser.ClientHandle, handle: Any, updates: dict[str, Any]) -> None:
        if updates:
            client._websock_connection.queue_message(_messages.GuiUpdateMessage(handle._impl.uuid, updates))

    def _recheck(self) -> None:
        """A control the presenter's tab enabled (shared) is enabled for every tab: disable it again
        for the followers (twice, since the shared and the per-tab streams are not ordered)."""
        pending: dict[str, int] = {}
        while not self._stop.wait(RECHECK_S):
            try:
                for h in self._inputs:
                    uuid, enabled = h._impl.uuid, not h.disabled
                    if enabled and not self._enabled_seen.get(uuid, False):
                        pending[uuid] = 2
                    self._enabled_seen[uuid] = enabled
                if not pending:
                    continue
                followers = [c for c in self.server.get_clients().values() if not self.is_presenter(c.client_id)]
                for uuid in list(pending):
                    for c in followers:
                        self._send(c, self._by_uuid[uuid], {"disabled": True})
                    pending[uuid] -= 1
                    if pending[uuid] <= 0:
                        del pending[uuid]
            except Exception:  # never let the thread die silently
                log.exception("presenter mode: re-disabling the followers' controls failed")

    def stop(self) -> None:
        """Stop the re-check thread."""
        self._stop.set()
