"""The part library of the workbench (no viser): benchmark parts, uploads kept in memory, the
parts a session names, and the options of the part dropdown."""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from pathlib import Path

from workbench.catalog import (
    DEFAULT_PART,
    embedded_part,
    embedded_parts,
    is_embedded,
    read_part_bytes,
    resolve_part,
)
from workbench.errors import PartError, WorkbenchError
from workbench.part import SUPPORTED_SUFFIXES, Part
from workbench.ui.session import PartRef, SessionError

#: The dropdown's embedded parts (benchmark patches first, then the other groups of the catalogue).
BENCH_NAMES: tuple[str, ...] = tuple(embedded_parts())
#: Uploads larger than this are refused (the panel states it).
MAX_UPLOAD_MB = 50.0
#: How many uploaded files the server keeps in memory (for switching back and for sessions).
UPLOADS_KEPT = 4


class UploadRefused(PartError):
    """An upload the library does not take (too large, wrong type, unreadable); the message says why."""


def sha1_of(data: bytes) -> str:
    """The SHA-1 of ``data`` as 40 hex digits (how sessions name files)."""
    return hashlib.sha1(data).hexdigest()


class PartLibrary:
    """Where the workbench's parts come from, with caches (thread-safe).

    Benchmark parts are built once; the last ``UPLOADS_KEPT`` uploads are kept as bytes (and
    parsed per unit); the dropdown offers the benchmarks and the recent non-benchmark parts."""

    def __init__(self, max_upload_mb: float = MAX_UPLOAD_MB) -> None:
        self.max_upload_mb = float(max_upload_mb)
        self.max_upload_bytes = int(max_upload_mb * 1024 * 1024)
        self._lock = threading.RLock()
        self._bench_parts: dict[str, Part] = {}
        self._uploads: OrderedDict[str, tuple[str, bytes]] = OrderedDict()  # sha1 -> (name, bytes)
        self._parsed: OrderedDict[tuple[str, str], Part] = OrderedDict()  # (sha1, units) -> Part
        self._extra_options: OrderedDict[str, PartRef] = OrderedDict()  # dropdown label -> ref

    # -- reading parts

    def initial(self, spec: str | None, units: str) -> tuple[Part, PartRef]:
        """The part to start on: a benchmark name or a mesh file (default the airfoil)."""
        spec = spec or DEFAULT_PART
        if is_embedded(spec) and not Path(spec).exists():
            return self.benchmark(spec), PartRef("benchmark", spec)
        part = resolve_part(spec, units=units)
        path = Path(spec)
        ref = PartRef("file", path.name, sha1_of(path.read_bytes()), units, str(path.resolve()))
        with self._lock:
            self._extra_options[ref.label] = ref
        return part, ref

    def benchmark(self, name: str) -> Part:
        """The embedded benchmark part ``name`` (built once)."""
        with self._lock:
            part = self._bench_parts.get(name)
        if part is None:
            part = embedded_part(name)
            with self._lock:
                self._bench_parts[name] = part
        return part

    def upload(self, name: str, content: bytes, units: str) -> tuple[Part, PartRef]:
        """Check and parse an uploaded mesh file in ``units`` and keep it; UploadRefused says why not."""
        if len(content) > self.max_upload_bytes:
            raise UploadRefused(
                f"{name} is {len(content) / 1024 / 1024:.3g} MB; the limit is {self.max_upload_mb:g} MB. "
                "Decimate the mesh in CAD (a few hundred thousand facets are plenty) and upload it again."
            )
        suffix = Path(name).suffix.lower()
        if suffix not in SUPPORTED_SUFFIXES:
            raise UploadRefused(
                f"{name}: unsupported file type {suffix or '(none)'}; upload an STL "
                f"(also accepted: {', '.join(SUPPORTED_SUFFIXES)})."
            )
        sha1 = sha1_of(content)
        try:
            part = self._parse_upload(name, content, sha1, units)
        except WorkbenchError as exc:
            msg = str(exc)
            sep = " " if msg.endswith((".", "?", "!")) else ". "
            raise UploadRefused(f"{msg}{sep}The current part and plan are kept.") from None
        with self._lock:
            self._uploads[sha1] = (name, content)
            self._uploads.move_to_end(sha1)
            while len(self._uploads) > UPLOADS_KEPT:
                old, _ = self._uploads.popitem(last=False)
                for key in [k for k in self._parsed if k[0] == old]:
                    del self._parsed[key]
        return part, PartRef("upload", name, sha1, units)

    def _parse_upload(self, name: str, content: bytes, sha1: str, units: str) -> Part:
        key = (sha1, units)
        with self._lock:
            part = self._parsed.get(key)
        if part is not None:
            return part
        part = read_part_bytes(content, name, source=f"upload:{name}", units=units)
        with self._lock:
            self._parsed[key] = part
            while len(self._parsed) > 2 * UPLOADS_KEPT:
                self._parsed.popitem(last=False)
        return part

    def content_of(self, ref: PartRef) -> bytes | None:
        """The file bytes of an uploaded or file part (what a session embeds), None for benchmarks."""
        if ref.kind == "upload":
            with self._lock:
                stored = self._uploads.get(ref.sha1 or "")
            return None if stored is None else stored[1]
        path = Path(ref.path or ref.name)
        return path.read_bytes() if ref.kind == "file" and path.is_file() else None

    def resolve(self, ref: PartRef, content: bytes | None = None) -> Part:
        """The part a session (or the dropdown) names; SessionError when this server cannot have it.
        ``content``: the session's embedded file, used when this server does not have the part."""
        if content is not None and ref.kind in ("upload", "file") and sha1_of(content) == ref.sha1:
            path = Path(ref.path or ref.name)
            if ref.kind == "upload" or not path.is_file():
                with self._lock:
                    self._uploads.setdefault(ref.sha1 or "", (Path(ref.name).name, content))
                ref = PartRef("upload", Path(ref.name).name, ref.sha1, ref.units)
        if ref.kind == "benchmark":
            if not is_embedded(ref.name):
                raise SessionError(f"the session's benchmark part {ref.name!r} does not exist here")
            return self.benchmark(ref.name)
        if ref.kind == "upload":
            with self._lock:
                stored = self._uploads.get(ref.sha1 or "")
            if stored is None:
                raise SessionError(
                    f"the session's part {ref.name} (sha1 {str(ref.sha1)[:12]}...) was uploaded to an earlier "
                    "server and this one no longer has it: upload the same file again, then load the session"
                )
            return self._parse_upload(stored[0], stored[1], ref.sha1 or "", ref.units)
        path = Path(ref.path or ref.name)
        if not path.is_file():
            raise SessionError(f"the session's part file {path} is not on this server")
        data = path.read_bytes()
        if sha1_of(data) != ref.sha1:
            raise SessionError(f"the part file {path} changed since the session was saved (sha1 differs)")
        return read_part_bytes(data, path.name, source=str(path), units=ref.units)

    def in_units(self, ref: PartRef, units: str) -> Part:
        """The uploaded or file part of ``ref`` read again in ``units``."""
        if ref.kind == "upload":
            with self._lock:
                stored = self._uploads.get(ref.sha1 or "")
            if stored is None:
                raise SessionError(f"{ref.name} is no longer on the server: upload it again")
            return self._parse_upload(stored[0], stored[1], ref.sha1 or "", units)
        return self.resolve(PartRef(ref.kind, ref.name, ref.sha1, units, ref.path))

    # -- the dropdown

    def remember(self, ref: PartRef) -> tuple[str, ...]:
        """Offer ``ref`` in the dropdown (non-benchmark parts, the most recent few); returns the options."""
        with self._lock:
            if ref.kind != "benchmark":
                self._extra_options.pop(ref.label, None)
                self._extra_options[ref.label] = ref
                while len(self._extra_options) > UPLOADS_KEPT:
                    self._extra_options.popitem(last=False)
            return self.options()

    def options(self) -> tuple[str, ...]:
        """The dropdown's labels: the benchmark names, then the recent other parts."""
        with self._lock:
            return BENCH_NAMES + tuple(self._extra_options)

    def option(self, label: str) -> PartRef | None:
        """The non-benchmark part behind a dropdown label (None if unknown)."""
        with self._lock:
            return self._extra_options.get(label)
