"""Several cameras in one world frame (camera/rig.py): relative poses, triangulation, and the check that their views
of one placement of the box agree, on cameras with a known truth."""

import dataclasses

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.calibration import CalibrationBox, calibrate_images, render_box_image
from armpose_gpu.camera.rig import (
    FRAME_MM,
    box_agreement,
    camera_place,
    relative_pose,
    triangulate,
    volume_coverage,
)

S45 = np.sin(np.radians(45))
# one frontal camera, one about 45 degrees to the side and a little higher, one 45 degrees to the other side
EYES = [(0.0, 1.2, 2.5), (2.5 * S45, 1.6, 2.5 * S45), (-2.4 * S45, 1.4, 2.4 * S45)]
TARGET = (0.0, 0.4, 0.0)
# four placements over the working volume (as tests/camera/test_calibration.py), every camera photographs each
PLACEMENTS = [
    {"centre": [0, 0.25, 0], "yaw_deg": 40},
    {"centre": [-0.6, 0.25, 0.1], "yaw_deg": 20},
    {"centre": [0.6, 0.25, 0.1], "yaw_deg": 60},
    {"centre": [0, 0.95, 0], "yaw_deg": 40},
]
# one more placement that no camera was calibrated from: what tests the world frame
CHECK = CalibrationBox(centre=(0.1, 0.6, 0.15), yaw_deg=30)


def cameras(n=2, size=(640, 480)):
    return [ap.Camera.look_at(eye=e, target=TARGET, image_size=size, fov_y_deg=50) for e in EYES[:n]]


def shifted(camera, d, yaw_deg=0.0):
    """The camera of a world frame moved by ``yaw_deg`` about +Y and then ``d``: what a camera calibrated on a box
    moved so reports (it maps the box.json positions to the pixels of the moved box)."""
    a = np.radians(yaw_deg)
    M = np.eye(4)
    M[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    M[:3, 3] = d
    return ap.Camera(camera.C @ M, image_size=camera.image_size, distortion=camera.distortion)


def moved(box, d, yaw_deg=0.0):
    """The box after the same move as :func:`shifted`."""
    a = np.radians(yaw_deg)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    return dataclasses.replace(box, centre=tuple(R @ np.array(box.centre) + d), yaw_deg=box.yaw_deg + yaw_deg)


# -- exact cameras: poses and triangulation ------------------------------------------------------------------------
def test_places_and_relative_poses_of_known_cameras():
    a, b, c = cameras(3)
    pa, pb = camera_place(a), camera_place(b)
    np.testing.assert_allclose(pa.centre, EYES[0], atol=1e-9)
    forward = np.subtract(TARGET, EYES[1])
    np.testing.assert_allclose(pb.direction, forward / np.linalg.norm(forward), atol=1e-9)
    assert pa.azimuth_deg == pytest.approx(0, abs=1e-9) and pb.azimuth_deg == pytest.approx(45)
    assert camera_place(c).azimuth_deg == pytest.approx(-45)
    assert pb.down_deg == pytest.approx(np.degrees(np.arctan2(1.2, 2.5)))
    r = relative_pose(a, b)
    assert r.baseline_m == pytest.approx(np.linalg.norm(np.subtract(EYES[1], EYES[0])))
    fa, fb = (np.subtract(TARGET, e) for e in EYES[:2])
    axes = np.degrees(np.arccos(fa @ fb / np.linalg.norm(fa) / np.linalg.norm(fb)))
    assert r.axes_deg == pytest.approx(axes)
    assert r.rotation_deg >= r.axes_deg - 1e-9 and r.rotation_deg < axes + 5  # the axes' angle plus a little roll
    # R and t map camera a's coordinates to camera b's, and b's centre sits at `position` in a's axes
    _, Ra, ta = a.decompose()
    _, Rb, tb = b.decompose()
    X = np.random.default_rng(0).uniform(-1, 1, (5, 3))
    np.testing.assert_allclose((X @ Ra.T + ta) @ r.R.T + r.t, X @ Rb.T + tb, atol=1e-9)
    np.testing.assert_allclose(Ra.T @ r.position + a.center, b.center, atol=1e-9)
    assert relative_pose(a, a).baseline_m == 0 and relative_pose(a, a).rotation_deg == pytest.approx(0, abs=1e-6)


def test_triangulation_through_lenses_recovers_the_points():
    cams = [
        ap.Camera(c.C, image_size=c.image_size, distortion=(k1, 0, 0, 0, 0))
        for c, k1 in zip(cameras(3), (-0.1, 0.0, -0.2))
    ]
    X = np.random.default_rng(1).uniform([-0.6, 0.0, -0.3], [0.6, 1.2, 0.5], (40, 3))
    px = [c.project(X, distort=True) for c in cams]
    px[2][:10] = np.nan  # view 2 does not see the first ten
    px[1][:5] = np.nan  # the first five are seen by view 0 only
    T = triangulate(cams, px)
    assert np.isnan(T[:5]).all()
    np.testing.assert_allclose(T[5:], X[5:], atol=1e-7)
    # with noise, the reweighted DLT stays within the noise's metres: 0.3 px at 2.7 m and f 515 px is 1.6 mm
    noisy = [p + np.random.default_rng(2 + k).normal(0, 0.3, p.shape) for k, p in enumerate(px)]
    err = np.linalg.norm(triangulate(cams, noisy)[10:] - X[10:], axis=1)
    assert np.median(err) < 0.003
    with pytest.raises(ValueError, match="for 3 cameras"):
        triangulate(cams, px[:2])


def test_coverage_of_the_working_volume():
    each, shared = volume_coverage(cameras(2))
    assert min(each) > 0.95 and shared > 0.95
    close = ap.Camera.look_at(eye=(0, 0.4, 1.2), target=TARGET)  # too close to see the arms' whole reach
    each, shared = volume_coverage([cameras(1)[0], close])
    assert each[1] < 0.5 and shared == pytest.approx(each[1], abs=0.01)


# -- photos of the box ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def check_photos():
    """The check placement photographed by the two true cameras (supersampled 2x: 0.2 s a photo)."""
    return [render_box_image(CHECK, c, seed=20 + k, supersample=2) for k, c in enumerate(cameras(2))]


def test_views_of_one_placement_agree(check_photos):
    a = box_agreement(cameras(2), check_photos, CHECK)
    assert len(a.keys) >= 24 and a.seen.all()
    assert a.median_mm < 1.5 and a.max_mm < 4.0
    assert all(a.view_px(k)[1] < 0.3 for k in range(2)) and a.one_world_frame


def test_a_camera_in_a_moved_frame_or_a_photo_of_a_moved_box_is_not_one_world_frame(check_photos):
    a, b = cameras(2)
    frame = box_agreement([a, shifted(b, (0.03, 0, 0.02), 2.0)], check_photos, CHECK)
    assert not frame.one_world_frame and frame.median_mm > 3 * FRAME_MM
    assert frame.worst_view() == 1 and frame.view_px(1, "known")[0] > 3.0 and frame.view_px(0, "known")[0] < 0.3
    photo = render_box_image(moved(CHECK, (0.03, 0, 0.02), 2.0), b, seed=30, supersample=2)
    moved_photo = box_agreement([a, b], [check_photos[0], photo], CHECK)
    assert not moved_photo.one_world_frame and moved_photo.worst_view() == 1


def test_photos_that_do_not_fit_the_cameras_are_refused(check_photos):
    from armpose_gpu.camera.calibration import CalibrationError

    cams = cameras(2)
    with pytest.raises(CalibrationError, match="1 photo"):
        box_agreement(cams, check_photos[:1], CHECK)
    with pytest.raises(CalibrationError, match="calibrated at 320x240"):
        box_agreement(cameras(2, (320, 240)), check_photos, CHECK, names=["a.png", "b.png"])
    with pytest.raises(CalibrationError, match="no marker.*b.png"):
        box_agreement(cams, [check_photos[0], np.full_like(check_photos[1], 128)], CHECK, names=["a.png", "b.png"])
    with pytest.raises(CalibrationError, match="one placement"):
        box_agreement(cams, check_photos, CalibrationBox(placements=PLACEMENTS))


# -- the whole procedure: every camera calibrated from the same placements, then checked on one more -------------
@pytest.mark.slow
def test_calibrated_rig_recovers_its_poses_and_tells_a_moved_box():
    truth = cameras(3)
    box = CalibrationBox(placements=PLACEMENTS)
    fits = []
    for k, cam in enumerate(truth):
        photos = [render_box_image(b, cam, seed=10 * k + i) for i, b in enumerate(box.placed())]
        fits.append(calibrate_images(photos, box).camera)
    for k in (1, 2):
        r, t = relative_pose(fits[0], fits[k]), relative_pose(truth[0], truth[k])
        print(
            f"camera {k}: baseline {r.baseline_m:.4f} (true {t.baseline_m:.4f}) m, rotation {r.rotation_deg:.2f} "
            f"({t.rotation_deg:.2f}) deg, axes {r.axes_deg:.2f} ({t.axes_deg:.2f}) deg"
        )
        assert abs(r.baseline_m - t.baseline_m) < 0.01
        assert abs(r.rotation_deg - t.rotation_deg) < 0.5 and abs(r.axes_deg - t.axes_deg) < 0.5
        assert np.degrees(np.arccos(np.clip((np.trace(r.R @ t.R.T) - 1) / 2, -1, 1))) < 0.5
    photos = [render_box_image(CHECK, cam, seed=50 + k) for k, cam in enumerate(truth)]
    a = box_agreement(fits, photos, CHECK)
    print(f"check placement: {len(a.keys)} corners, median {a.median_mm:.2f} mm, max {a.max_mm:.2f} mm")
    assert a.one_world_frame and a.median_mm < 2.0 and a.max_mm < 5.0
    assert all(a.view_px(k)[0] < 0.2 for k in range(3))
    # camera 1's photos were all of a box moved by 3.6 cm and turned 2 degrees (marks on the floor shifted): its
    # calibration is as good as ever on its own, but in another frame
    shifted_box = CalibrationBox(
        placements=[
            {"centre": list(moved(b, (0.03, 0, 0.02), 2.0).centre), "yaw_deg": b.yaw_deg + 2} for b in box.placed()
        ]
    )
    photos1 = [render_box_image(b, truth[1], seed=70 + i) for i, b in enumerate(shifted_box.placed())]
    r1 = calibrate_images(photos1, box)
    assert r1.rms < 0.4  # nothing in camera 1's own fit shows it
    for views in ([0, 1], [0, 1, 2]):
        bad = box_agreement([[fits[0], r1.camera, fits[2]][v] for v in views], [photos[v] for v in views], CHECK)
        print(f"moved box for camera 1, views {views}: median {bad.median_mm:.1f} mm, max {bad.max_mm:.1f} mm")
        assert not bad.one_world_frame and bad.median_mm > 2 * FRAME_MM and bad.worst_view() == 1
