"""Session files: a small JSON naming the part, the UI parameters, the units and the part's
placement in the robot cell (no viser here).

A session names a benchmark part, or an uploaded file by name and SHA-1, or a file on the server's
disk by path and SHA-1; an uploaded or file part is also embedded (its file's bytes, zlib-compressed,
base64), so the session loads on any server, also after a restart.
"""

from __future__ import annotations

import base64
import hashlib
import json
import zlib
from dataclasses import dataclass
from typing import Any

from workbench.errors import WorkbenchError
from workbench.frames import UNIT_TO_MM

SESSION_FORMAT = "workbench-session"
SESSION_VERSION = 1
#: ScanParams fields the panel controls, in panel order.
UI_PARAMS = ("theta_t_deg", "scan_width_mm", "depth_of_field_mm", "standoff_mm", "step_mm", "rate_hz",
             "min_region_mm2", "skip_facets", "only_facets")
#: Parameters older sessions may lack, with the value they then get (the region choice: none).
OPTIONAL_PARAMS = {"min_region_mm2": 0.0, "skip_facets": (), "only_facets": ()}
PART_KINDS = ("benchmark", "upload", "file")
#: Placement fields (part frame in the robot base frame: mm and a rotation about Z in degrees).
PLACEMENT_KEYS = ("x_mm", "y_mm", "z_mm", "rz_deg")
#: A session with an embedded part of the largest upload (50 MB, compressed, base64) stays below this.
MAX_SESSION_BYTES = 100_000_000


class SessionError(WorkbenchError):
    """A session file that cannot be loaded (the message says why and what to do)."""


#: How the part can be coloured (a session keeps one): by region, by depth layer, by B-rep face
#: type (parts read from STEP/IGES). ``workbench.ui.draw`` draws them.
COLOUR_MODES = ("region", "layer", "face")

@dataclass(frozen=True)
class PartRef:
    """Where the current part came from.

    kind: 'benchmark' (name is the benchmark name), 'upload' (name is the uploaded file's name,
    sha1 its content's SHA-1) or 'file' (path on the server, sha1 of its content).
    units: the length unit the file was read in ('mm' for benchmarks).
    """

    kind: str
    name: str
    sha1: str | None = None
    units: str = "mm"
    path: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """The reference as the session file stores it."""
        d: dict[str, Any] = {"kind": self.kind, "name": self.name, "units": self.units}
        if self.sha1 is not None:
            d["sha1"] = self.sha1
        if self.path is not None:
            d["path"] = self.path
        return d

    @property
    def label(self) -> str:
        """The part dropdown's label of this part."""
        return self.name if self.kind == "benchmark" else f"{self.kind}: {self.name}"


@dataclass(frozen=True)
class Session:
    """What a session file holds: the part, the ScanParams values, units, colouring, placement, method."""

    part: PartRef
    params: dict[str, Any]
    units: str
    colour_by: str = "region"
    #: x_mm, y_mm, z_mm, rz_deg; None in a session saved without one (the placement is kept).
    placement: dict[str, float] | None = None
    #: the planner (``workbench.plan.alternatives.METHODS``); "article" in older sessions.
    method: str = "article"
    #: the part file's bytes (uploads and files; None for benchmark parts and older sessions)
    part_bytes: bytes | None = None


def session_to_json(session: Session) -> str:
    """The session file's JSON text."""
    doc = {
        "format": SESSION_FORMAT,
        "version": SESSION_VERSION,
        "part": session.part.as_dict(),
        "params": {k: list(v) if isinstance(v, tuple) else v for k, v in session.params.items() if k in UI_PARAMS},
        "units": session.units,
        "colour_by": session.colour_by,
        "method": session.method,
    }
    if session.placement is not None:
        doc["placement"] = {k: session.placement[k] for k in PLACEMENT_KEYS}
    if session.part_bytes is not None:
        doc["part"]["embedded"] = {"encoding": "zlib+base64",
                                   "data": base64.b64encode(zlib.compress(session.part_bytes, 9)).decode("ascii")}
    return json.dumps(doc, indent=1) + "\n"


def _embedded(part: dict) -> bytes | None:
    """The embedded part file of a session's ``part`` entry (checked against its sha1), or None."""
    emb = part.get("embedded")
    if emb is None:
        return None
    if not isinstance(emb, dict) or emb.get("encoding") != "zlib+base64" or not isinstance(emb.get("data"), str):
        raise SessionError("the session's embedded part must have \"encoding\": \"zlib+base64\" and its data")
    try:
        content = zlib.decompress(base64.b64decode(emb["data"], validate=True))
    except (ValueError, zlib.error):
        raise SessionError("the session's embedded part is damaged (not zlib+base64 data)") from None
    if hashlib.sha1(content).hexdigest() != part.get("sha1"):
        raise SessionError("the session's embedded part does not match its sha1: the file was changed")
    return content


def session_from_json(data: bytes | str) -> Session:
    """Parse and check a session file; SessionError says what is wrong."""
    if isinstance(data, bytes):
        if len(data) > MAX_SESSION_BYTES:
            raise SessionError(f"a session file is a small JSON; this one has {len(data):,} bytes")
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError:
            raise SessionError("the session file is not text (UTF-8 JSON): did you pick the right file?") from None
    try:
        doc = json.loads(data)
    except json.JSONDecodeError as exc:
        raise SessionError(f"the session file is not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(doc, dict) or doc.get("format") != SESSION_FORMAT:
        raise SessionError("this JSON is not a workbench session (no \"format\": \"workbench-session\")")
    if doc.get("version") != SESSION_VERSION:
        raise SessionError(f"session version {doc.get('version')!r} is not supported (expected {SESSION_VERSION})")
    part = doc.get("part")
    if not isinstance(part, dict) or part.get("kind") not in PART_KINDS or not isinstance(part.get("name"), str):
        raise SessionError(f"the session's part must have a kind ({', '.join(PART_KINDS)}) and a name")
    units = doc.get("units", "mm")
    part_units = part.get("units", units)
    for u in (units, part_units):
        if u not in UNIT_TO_MM:
            raise SessionError(f"unknown units {u!r} in the session: use one of {', '.join(UNIT_TO_MM)}")
    sha1 = part.get("sha1")
    if part["kind"] in ("upload", "file") and not isinstance(sha1, str):
        raise SessionError(f"the session's {part['kind']} part {part['name']!r} has no sha1")
    params = doc.get("params")
    if not isinstance(params, dict):
        raise SessionError("the session has no params")
    values: dict[str, Any] = {}
    for key in UI_PARAMS:
        v = params.get(key, OPTIONAL_PARAMS.get(key))
        if key in ("skip_facets", "only_facets"):
            if not isinstance(v, list | tuple) or not all(isinstance(i, int) and not isinstance(i, bool) for i in v):
                raise SessionError(f"the session's {key} must be a list of facet indices, got {v!r}")
            values[key] = tuple(v)
            continue
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise SessionError(f"the session's parameter {key} must be a number, got {v!r}")
        values[key] = float(v)
    from workbench.plan.alternatives import METHODS

    colour_by = doc.get("colour_by", "region")
    if colour_by not in COLOUR_MODES:
        colour_by = "region"

    method = doc.get("method", "article")
    if method not in METHODS:
        raise SessionError(f"unknown planning method {method!r} in the session: use one of {', '.join(METHODS)}")
    placement = doc.get("placement")
    if placement is not None:
        if not isinstance(placement, dict):
            raise SessionError("the session's placement must be a mapping of x_mm, y_mm, z_mm, rz_deg")
        checked: dict[str, float] = {}
        for key in PLACEMENT_KEYS:
            v = placement.get(key)
            if isinstance(v, bool) or not isinstance(v, int | float) or v != v or abs(v) == float("inf"):
                raise SessionError(f"the session's placement {key} must be a finite number, got {v!r}")
            checked[key] = float(v)
        placement = checked
    ref = PartRef(
        kind=part["kind"], name=part["name"], sha1=sha1, units=part_units,
        path=part.get("path") if isinstance(part.get("path"), str) else None,
    )
    return Session(part=ref, params=values, units=units, colour_by=colour_by, placement=placement, method=method,
                   part_bytes=_embedded(part) if ref.kind in ("upload", "file") else None)
