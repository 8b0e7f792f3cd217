"""The simulated line scanner on flat plates and steps: geometry, depth window, angle, occlusion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sim_support import plate, pose_down

from workbench.errors import ParameterError
from workbench.frames import make_pose
from workbench.sim.scanner import (
    ANGLE,
    CAMERA,
    DEPTH,
    MEASURED,
    MISS,
    LineScanner,
    RayCaster,
    has_embree,
    simulate_scans,
)

H, W, DOF = 240.0, 100.0, 100.0


def test_embree_is_used():
    assert has_embree()
    v, f = plate()
    assert RayCaster(v, f).backend == "embree"


def test_embree_scene_from_object_rows_is_the_plain_one():
    """The caster's scene (built from object arrays of the numbers) hits as one built from the plain
    float32 / int32 arrays, ray for ray; the normals given are the ones it would compute."""
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    from workbench.part import facet_normals

    rng = np.random.default_rng(4)
    v = rng.normal(size=(400, 3)) * [80.0, 60.0, 10.0]
    f = np.array([rng.choice(400, 3, replace=False) for _ in range(700)])
    caster = RayCaster(v, f)
    plain = rtcore_scene.EmbreeScene()
    TriangleMesh(scene=plain, vertices=(caster.vertices - caster.centre).astype(np.float32), indices=f.astype(np.int32))
    origins = (rng.normal(size=(20_000, 3)) * [80.0, 60.0, 5.0] + [0.0, 0.0, 100.0]).astype(np.float32)
    directions = (rng.normal(size=(20_000, 3)) * [0.3, 0.3, 0.0] - [0.0, 0.0, 1.0]).astype(np.float32)
    hits = caster._scene.run(origins, directions)
    assert (hits >= 0).sum() > 1000 and np.array_equal(hits, plain.run(origins, directions))
    assert np.array_equal(RayCaster(v, f, normals=facet_normals(v[f])).plane_d, caster.plane_d)


def test_flat_plate_points_on_plate_and_width():
    v, f = plate()
    scanner = LineScanner()
    scan = simulate_scans((v, f), [pose_down(10.0, -20.0, H)], scanner)
    assert scan.valid.all(), "every ray of a plate at the best distance is measured"
    x, z = scan.x_mm[0], scan.z_mm[0]
    # In the scanner frame the plate is at z_s = H exactly; the line is w wide there.
    assert np.allclose(z, H, atol=1e-9)
    assert x[0] == pytest.approx(-W / 2, abs=1e-9) and x[-1] == pytest.approx(W / 2, abs=1e-9)
    assert np.all(np.diff(x) > 0)
    assert scanner.fan_angle_deg == pytest.approx(math.degrees(2 * math.atan(W / (2 * H))))
    p = scan.points_part()
    assert np.abs(p[:, 2]).max() < 1e-9, "points lie exactly on the plate"
    assert np.abs(p[:, 1] + 20.0).max() < 1e-9, "the laser plane is the scanner's X-Z plane"
    assert scan.stats["rays"] == 640 and scanner.points == 640


@pytest.mark.parametrize("dz", [-DOF / 2 + 1.0, -20.0, 0.0, 30.0, DOF / 2 - 1.0])
def test_profile_width_follows_the_fan(dz):
    v, f = plate(size=800.0)
    scan = simulate_scans((v, f), [pose_down(0.0, 0.0, H + dz)], LineScanner())
    x = scan.x_mm[0]
    assert scan.valid.all()
    assert x[-1] - x[0] == pytest.approx(W * (H + dz) / H, rel=1e-12)
    assert np.allclose(scan.z_mm[0], H + dz)


def test_depth_window_respected():
    v, f = plate(size=800.0)
    lo, hi = H - DOF / 2, H + DOF / 2
    heights = [lo - 0.5, lo + 0.5, hi - 0.5, hi + 0.5]
    scan = simulate_scans((v, f), [pose_down(0, 0, z) for z in heights], LineScanner())
    assert (scan.status[0] == DEPTH).all() and (scan.status[3] == DEPTH).all()
    assert scan.valid[1].all() and scan.valid[2].all()
    z = scan.z_mm[scan.valid]
    assert z.min() >= lo and z.max() <= hi
    # A window given at the scanner follows.
    narrow = LineScanner(depth_of_field_mm=20.0)
    scan = simulate_scans((v, f), [pose_down(0, 0, H + 9.0), pose_down(0, 0, H + 11.0)], narrow)
    assert scan.valid[0].all() and (scan.status[1] == DEPTH).all()


@pytest.mark.parametrize("reference", ["axis", "ray"])
def test_direction_angle_limit(reference):
    """A plate tilted about the motion axis: measured up to the limit, rejected beyond it."""
    v, f = plate(size=600.0)
    scanner = LineScanner(max_angle_deg=30.0, angle_reference=reference)
    half_fan = scanner.fan_angle_deg / 2
    for tilt, expect in [(29.0, "all"), (31.0, "none")]:
        R = Rotation.from_euler("y", tilt, degrees=True).as_matrix()
        vt = v @ R.T
        scan = simulate_scans((vt, f), [pose_down(0, 0, H)], scanner)
        st = scan.status[0]
        hit = st != MISS
        assert hit.all()
        normal = R @ [0, 0, 1.0]
        if reference == "axis":
            # The scanner axis is -Z: the angle is the tilt for every ray.
            assert (st == MEASURED).all() if expect == "all" else (st == ANGLE).all()
        else:
            d = scanner.directions @ np.diag([1.0, -1.0, -1.0]).T
            angle = np.degrees(np.arccos(np.clip(-d @ normal, -1, 1)))
            assert np.all((st == MEASURED) == (angle <= 30.0 + 1e-9))
            assert angle.max() == pytest.approx(tilt + half_fan, abs=1e-6)
            assert (st == MEASURED).any() and (st == ANGLE).any()


def test_back_faces_are_never_measured():
    v, f = plate()
    scan = simulate_scans((v, f[:, ::-1]), [pose_down(0, 0, H)], LineScanner(max_angle_deg=90.0))
    assert not scan.valid.any()
    assert (scan.status[0] == ANGLE).all()


def test_occlusion_first_hit_only():
    """A small plate 30 mm above a large one hides it: only the first hit counts."""
    v1, f1 = plate(size=600.0, z=0.0)
    v2, f2 = plate(size=40.0, n=2, z=30.0)
    v = np.vstack([v1, v2])
    f = np.vstack([f1, f2 + len(v1)])
    scan = simulate_scans((v, f), [pose_down(0, 0, H + 15.0)], LineScanner())
    p = scan.points_part()
    top = np.abs(p[:, 0]) <= 20.0 + 1e-9
    assert np.allclose(p[top, 2], 30.0)
    assert np.allclose(p[~top, 2], 0.0)
    assert top.sum() > 100 and (~top).sum() > 100
    # No point of the lower plate under the upper one.
    assert not np.any((np.abs(p[:, 0]) < 19.0) & (np.abs(p[:, 2]) < 1e-6))


def test_camera_occlusion_optional():
    """A wall beside the line hides it from a camera offset across the laser plane."""
    v1, f1 = plate(size=600.0, z=0.0)
    # A vertical wall at y = -15 (part frame), 60 mm tall, facing -y, between the line and the camera.
    wall = np.array([[-300, -15, 0], [300, -15, 0], [300, -15, 60], [-300, -15, 60]], float)
    fw = np.array([[0, 2, 1], [0, 3, 2]])
    v = np.vstack([v1, wall])
    f = np.vstack([f1, fw + len(v1)])
    # Scanner Y_s = -Y_part: a camera at +80 mm along Y_s sits at y = -80 (behind the wall).
    plain = simulate_scans((v, f), [pose_down(0, 0, H)], LineScanner())
    cam = simulate_scans((v, f), [pose_down(0, 0, H)], LineScanner(camera_mm=(0.0, 80.0, 0.0)))
    assert plain.valid.all()
    assert (cam.status == CAMERA).all()
    other_side = simulate_scans((v, f), [pose_down(0, 0, H)], LineScanner(camera_mm=(0.0, -80.0, 0.0)))
    assert other_side.valid.all()


def test_noise_in_z_only():
    v, f = plate(size=800.0)
    poses = [pose_down(x, 0.0, H) for x in np.linspace(-50, 50, 20)]
    scan = simulate_scans((v, f), poses, LineScanner(noise_z_um=12.0), seed=3)
    dz = scan.z_mm[scan.valid] - H
    assert abs(dz.std() - 0.012) < 0.0005 and abs(dz.mean()) < 0.001
    exact = simulate_scans((v, f), poses, LineScanner())
    assert np.array_equal(scan.x_mm, exact.x_mm)
    again = simulate_scans((v, f), poses, LineScanner(noise_z_um=12.0), seed=3)
    assert np.array_equal(scan.z_mm, again.z_mm)


def test_fan_angle_given():
    v, f = plate(size=800.0)
    scan = simulate_scans((v, f), [pose_down(0, 0, H)], LineScanner(fan_deg=30.0, points=101))
    x = scan.x_mm[0]
    assert len(x) == 101
    assert x[-1] == pytest.approx(H * math.tan(math.radians(15.0)))


def test_tilted_scanner_pose_general():
    """Any pose: every measured point, mapped through the pose, lies on the plate, in the laser plane."""
    v, f = plate(size=1000.0, n=10)
    rng = np.random.default_rng(0)
    poses = []
    for _ in range(50):
        R = Rotation.from_rotvec(rng.normal(size=3) * 0.2).as_matrix() @ np.diag([1.0, -1.0, -1.0])
        poses.append(make_pose(R, np.array([*rng.uniform(-100, 100, 2), H + rng.uniform(-20, 20)])))
    scan = simulate_scans((v, f), poses, LineScanner(max_angle_deg=90.0), batch_rays=3000)
    p = scan.points_part()
    assert scan.point_count > 0.9 * 50 * 640
    assert np.abs(p[:, 2]).max() < 1e-8
    pts, prof = scan.points_scanner()
    assert np.all(pts[:, 1] == 0.0)


def test_bad_scanner_parameters():
    with pytest.raises(ParameterError):
        LineScanner(width_mm=0.0)
    with pytest.raises(ParameterError):
        LineScanner(points=1)
    with pytest.raises(ParameterError):
        LineScanner(angle_reference="normal")
    with pytest.raises(ParameterError):
        LineScanner(depth_of_field_mm=500.0)
    with pytest.raises(ParameterError):
        LineScanner(camera_mm=(1.0, 2.0))


def test_benchmark_programs_simulated(programs, scans):
    """Every exported scan pose gives a profile; the fan's rays are within the window and angle."""
    for name, (_plan, program) in programs.items():
        scan = scans[name]
        assert scan.profiles == int((program.exported & (program.trigger == 1)).sum())
        z = scan.z_mm[scan.valid]
        lo, hi = scan.scanner.window_mm
        assert z.min() >= lo and z.max() <= hi
        assert scan.point_count > 0.5 * scan.profiles * 640, name
        # Throughput is reported by `workbench bench`, not asserted: the machine is shared.
        assert scan.stats["rays"] == scan.profiles * 640 and scan.stats["rays_per_s"] > 0
