"""The downloads of the browser workbench packed into one file: a zip of the exported files."""

from __future__ import annotations

import io
import zipfile


def zip_files(files: dict[str, str]) -> bytes:
    """The files (name -> text) in one deflated zip; fixed timestamps, so the same files give the same bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name, text in files.items():
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, text)
    return buf.getvalue()
