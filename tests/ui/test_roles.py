"""Presenter mode in process: the gate drops a follower's GUI change before any callback sees it
and lets the presenter's through; the shared mode lets everyone change the plan."""

from __future__ import annotations

import asyncio

from viser import _messages


def test_gate_drops_a_followers_change_and_passes_the_presenters(make_app):
    app = make_app("rotary", robot=False, present=True, presenter_key="abc")
    roles = app.roles
    assert roles.key == "abc" and roles.presenter_id is None
    roles.presenter_id = 7  # as if tab 7 had connected first
    uuid = app.controls.theta_t._impl.uuid
    asyncio.run(roles._gated(8, _messages.GuiUpdateMessage(uuid, {"value": 45.0})))
    assert app.controls.theta_t.value == 30 and roles.refused == 1
    asyncio.run(roles._gated(7, _messages.GuiUpdateMessage(uuid, {"value": 45.0})))
    # Passed on to viser's GUI handler (which runs the callbacks only for a connected tab).
    assert app.controls.theta_t.value == 45 and roles.refused == 1


def test_shared_mode_has_no_presenter(make_app):
    app = make_app("rotary", robot=False)
    assert app.roles.key is None and app.roles.is_presenter(123)
    assert "Every tab" in app.roles.notice.content


def test_cli_serve_present_and_record_options():
    from workbench.cli import build_parser

    parser = build_parser()
    assert parser.parse_args(["serve", "--present"]).present is True
    assert parser.parse_args(["serve"]).present is False
    args = parser.parse_args(["record", "rotary", "--width", "80", "--robot", "none", "--out", "d.html"])
    assert (args.part, args.width, args.robot, args.out, args.no_simulate) == ("rotary", 80.0, "none", "d.html", False)
