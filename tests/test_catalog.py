"""The part catalogue (workbench.catalog): names, resolve_part, the one reading wrapper, the real-mesh folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.catalog import (
    BENCHMARK_NAMES,
    DEFAULT_PART,
    REAL_MESHES_ENV,
    embedded_parts,
    read_part_bytes,
    reading_part,
    real_meshes_dir,
    resolve_part,
)
from workbench.cli import build_parser
from workbench.errors import PartError

REPO = Path(__file__).resolve().parents[1]


def test_names_are_spelled_once():
    assert BENCHMARK_NAMES == ("airfoil", "rotary", "freeform")
    assert DEFAULT_PART in BENCHMARK_NAMES
    assert set(BENCHMARK_NAMES) <= set(embedded_parts())


def test_resolve_part_by_name_default_and_file():
    by_name = resolve_part("rotary")
    assert by_name.name == "rotary" and by_name.source == "embedded:rotary"
    assert resolve_part(None).name == DEFAULT_PART
    from_file = resolve_part(str(REPO / "parts" / "rotary.stl"))
    assert from_file.facet_count == by_name.facet_count
    assert resolve_part("rotary", units="m").extents_mm.max() == pytest.approx(1000 * by_name.extents_mm.max())


def test_unknown_name_lists_the_embedded_parts():
    with pytest.raises(PartError, match="airfoil, rotary, freeform"):
        resolve_part("propeller")


def test_the_reading_wrapper_names_the_file():
    with pytest.raises(PartError, match=r"^part\.stl could not be read: ValueError: boom$"):
        with reading_part("part.stl"):
            raise ValueError("boom")
    with pytest.raises(PartError, match="empty"):  # the reader's own message passes through
        read_part_bytes(b"", "upload.stl")
    data = (REPO / "parts" / "rotary.stl").read_bytes()
    assert read_part_bytes(data, "rotary.stl", source="upload:rotary.stl").name == "rotary"


def test_real_meshes_folder_option_then_env(monkeypatch, tmp_path):
    monkeypatch.setenv(REAL_MESHES_ENV, str(tmp_path / "env"))
    assert real_meshes_dir(str(tmp_path / "opt")) == tmp_path / "opt"
    assert real_meshes_dir(None) == tmp_path / "env"
    args = build_parser().parse_args(["bench", "--quick", "--real-meshes", "meshes"])
    assert args.real_meshes == "meshes"
