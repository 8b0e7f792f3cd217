"""The tool check's ray witnesses on chunked parts (plan/housing.py ``_witnessed``): contacts found by
rays inside and beside the tool's shapes, the same answers as the fcl test alone."""

from __future__ import annotations

import numpy as np
import pytest

import workbench.plan.housing as housing
from workbench.frames import make_pose, scanner_rotation
from workbench.machined import thin_tray
from workbench.part import part_from_arrays
from workbench.plan.housing import HousingCheck, shipped_housing
from workbench.plan.tool_geometry import witness_segments

pytestmark = pytest.mark.skipif(not housing.has_embree(), reason="the witnesses need embree")


@pytest.fixture(scope="module")
def tray():
    return part_from_arrays(*thin_tray(), name="thin_tray", source="embedded:thin_tray")


def _lines_over(tray, lines: int = 40, poses: int = 30, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """(n, 4, 4) poses along straight lines (1 mm steps along the scanner's y) over and into the tray,
    looking down and tilted; (n,) the line of each pose."""
    rng = np.random.default_rng(seed)
    lo, hi = tray.vertices.min(axis=0), tray.vertices.max(axis=0)
    T, group = [], []
    for g in range(lines):
        z = np.r_[rng.uniform(-0.7, 0.7, 2), -1.0]
        a = rng.uniform(0, 2 * np.pi)
        R = scanner_rotation(z / np.linalg.norm(z), np.array([np.cos(a), np.sin(a), 0.0]))
        start = rng.uniform(lo - 40.0, hi + 40.0)
        start[2] = rng.uniform(lo[2] + 10.0, hi[2] + 120.0)
        T.append(make_pose(np.broadcast_to(R, (poses, 3, 3)), start + np.arange(poses)[:, None] * R[:, 1]))
        group += [g] * poses
    return np.concatenate(T), np.array(group)


def _chunked(tray, monkeypatch, witness: bool) -> HousingCheck:
    monkeypatch.setattr(housing, "CHUNK_TRIANGLES", 10)
    monkeypatch.setattr(housing, "CHUNK_SIZE", 40)
    monkeypatch.setattr(housing, "WITNESS", witness)
    return HousingCheck(tray.vertices, tray.faces, shipped_housing())


def test_witnessed_contacts_are_contacts_and_answers_stay_the_fcl_tests(tray, monkeypatch):
    T, group = _lines_over(tray)
    plain = _chunked(tray, monkeypatch, False)
    expected = plain.contacts(T)
    assert expected.any() and not expected.all()
    check = _chunked(tray, monkeypatch, True)
    # The witnesses alone: every one a contact of the fcl test, and they find some.
    witnessed = check._witnessed(T, np.ones((len(T), len(check._T_shapes)), dtype=bool))
    assert witnessed.any() and not (witnessed & ~expected).any()
    assert np.array_equal(check.contacts(T), expected)
    assert check.chunks_built <= plain.chunks_built
    # Grouped by line: the first contact of each line, as the fcl test alone gives it.
    assert np.array_equal(_chunked(tray, monkeypatch, True).contacts(T, group), plain.contacts(T, group))


def test_witness_segments_stay_within_the_offset_of_the_shape():
    for shape in shipped_housing().all_shapes():
        seg = witness_segments(shape, 5.0)
        points = (seg[:, :1] + np.linspace(0.0, 1.0, 11)[None, :, None] * (seg[:, 1:] - seg[:, :1])).reshape(-1, 3)
        s = np.asarray(shape.size_mm)
        if shape.kind == "box":
            outside = np.maximum(np.abs(points) - 0.5 * s, 0.0)
            assert np.linalg.norm(outside, axis=1).max() <= 5.0 + 1e-9
        else:  # inside the cylinder (radius s[0], length s[1] along z)
            assert np.hypot(points[:, 0], points[:, 1]).max() <= s[0] and np.abs(points[:, 2]).max() <= 0.5 * s[1]
