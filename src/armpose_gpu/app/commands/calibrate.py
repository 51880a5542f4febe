"""`armpose-gpu calibration-target`, `armpose-gpu calibrate` and `armpose-gpu cameras`: the printed box, the
camera fitted to photos of it, and several such cameras checked for one world frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import (
    FORCE_HELP,
    CliError,
    add_command,
    no_repeats,
    number,
    output_paths,
    positive_float,
    prepare_output_dir,
)


def cmd_calibration_target(args) -> int:
    import cv2

    from ...camera.calibration import CalibrationBox

    out = Path(args.out)
    # everything is checked and drawn before anything is written
    box = CalibrationBox(size=tuple(args.size), grid=tuple(args.grid), centre=tuple(args.centre), yaw_deg=args.yaw)
    px_per_m = args.dpi / 0.0254
    pages = {}
    for face in box.faces:
        cell, _, _ = box._cell(face)
        side = cell * box.marker_fraction * px_per_m
        w, h = box.face_size(face)
        if w * h * px_per_m**2 > 200e6:
            raise CliError(
                f"at --dpi {args.dpi:g} the {face} page would be {w * px_per_m:.0f} x {h * px_per_m:.0f} px, "
                "over 200 megapixels; lower --dpi (150-300 is plenty) or the box --size"
            )
        if side < 28:
            raise CliError(
                f"at --dpi {args.dpi:g} the markers would be {side:.0f} px wide, too few to print sharply "
                "(at least 28, 4 per marker bit): raise --dpi or the box --size"
            )
        pages[face] = box.page_image(face, px_per_m)
    from ..outputs import staged_folder

    prepare_output_dir(out, args.force, "calibration-target")
    with staged_folder(out) as work:  # box.json and the pages replace those in out together
        box.save(work / "box.json")
        for face in box.faces:
            if not cv2.imwrite(str(work / f"face_{face}.png"), pages[face]):
                raise CliError(f"OpenCV could not write the page {out / f'face_{face}.png'}")
    print(
        f"box {box.size[0]} x {box.size[1]} x {box.size[2]} m, {box.dictionary}, "
        f"{box.grid[0]}x{box.grid[1]} markers per face"
    )
    for face in box.faces:
        w, h = box.face_size(face)
        path = out / f"face_{face}.png"
        print(
            f"  {path}: print at exactly {w * 1000:.0f} x {h * 1000:.0f} mm ({args.dpi:g} dpi) "
            f"and glue on the {face} face"
        )
    print(f"  {out / 'box.json'}: the box description (edit centre / yaw_deg / placements to where the box stands)")
    return 0


def add_calibration_target(sub) -> None:
    c = add_command(
        sub,
        "calibration-target",
        "write the printable pages and the description of a calibration box",
        "Writes one printable page of ArUco markers per face of the calibration box (face_front.png,\n"
        "face_top.png, face_left.png, face_right.png) and box.json, the box's description that\n"
        "`armpose-gpu calibrate` reads (every field written; edit centre, yaw_deg and placements to where\n"
        "the box stands, docs/calibration.md). Nothing is written when an option is out of range.",
        "  armpose-gpu calibration-target -o calibration-box\n"
        "  armpose-gpu calibration-target -o box40 --size 0.4 0.4 0.4 --grid 2 2 --dpi 300",
    )
    c.add_argument("-o", "--out", default="calibration-box", help="output folder")
    c.add_argument(
        "--size",
        type=number(float, low=0.05, high=5.0, what=" metres"),
        nargs=3,
        default=(0.5, 0.5, 0.5),
        metavar=("W", "H", "D"),
        help="box width (X), height (Y), depth (Z) in metres",
    )
    c.add_argument(
        "--grid",
        type=number(int, low=1, high=20),
        nargs=2,
        default=(3, 3),
        metavar=("COLS", "ROWS"),
        help="markers per face",
    )
    c.add_argument(
        "--centre",
        type=number(float, low=-10.0, high=10.0, what=" metres"),
        nargs=3,
        default=(0.0, 0.25, 0.0),
        metavar=("X", "Y", "Z"),
        help="box centre in world metres (origin: the subject's waist centre)",
    )
    c.add_argument(
        "--yaw",
        type=number(float, low=-360.0, high=360.0, what=" degrees"),
        default=40.0,
        help="box rotation about +Y in degrees (40: two side faces seen)",
    )
    c.add_argument(
        "--dpi",
        type=number(float, low=0, low_open=True, high=2400.0, what=" dpi"),
        default=150.0,
        help="resolution of the printable pages",
    )
    c.add_argument(
        "--force", action="store_true", help="write into a non-empty output folder (replacing its box files)"
    )
    c.set_defaults(func=cmd_calibration_target)


def _show_paths(show: str, n: int) -> list[Path]:
    """One check image per photo: the name itself for one photo, NAME_0.png, NAME_1.png, ... for several."""
    show = Path(show)
    if n <= 1:
        return [show]
    return [show.with_name(f"{show.stem}_{k}{show.suffix or '.png'}") for k in range(n)]


def _draw_check(img, result, k, box) -> np.ndarray:
    """Photo ``k`` with its detected corners (blue), their reprojection through the fitted lens (green; red
    over 1 px) and the box's edges (yellow)."""
    import cv2

    def pt(v):
        return tuple(int(round(c)) for c in v)

    cam = result.camera
    mine = np.ones(len(result.points3d), bool) if result.photos is None else result.photos == k
    for p, e in zip(cam.project(result.points3d[mine], distort=True), result.errors[mine]):
        cv2.circle(img, pt(p), 3, (0, 255, 0) if e < 1 else (0, 0, 255), 1, cv2.LINE_AA)
    for q in result.points2d[mine]:
        cv2.drawMarker(img, pt(q), (255, 0, 0), cv2.MARKER_CROSS, 6, 1)
    if box is not None:
        for a, b in box.edges():
            s = np.linspace(0, 1, 24)[:, None]
            line = cam.project(a + s * (b - a), distort=True)  # curved through the lens
            cv2.polylines(
                img, [np.round(line).astype(np.int32).reshape(-1, 1, 2)], False, (0, 255, 255), 1, cv2.LINE_AA
            )
    return img


def cmd_calibrate(args) -> int:
    from ...camera.calibration import CalibrationError

    no_repeats("images", args.images)
    inputs = [*args.images, args.box, args.csv]
    n_shows = (1 if args.csv else len(args.images)) if args.show else 0
    if args.show and Path(args.show).suffix.lower() not in (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"):
        raise CliError(f"--show {args.show}: check images are written as .png (or .jpg); give a name such as check.png")
    shows = _show_paths(args.show, n_shows) if args.show else []
    planned = output_paths(args, {"-o": args.out, **{f"--show ({p.name})": p for p in shows}}, inputs=inputs)
    out = planned["-o"]
    result, images, boxes = _fit(args)
    problems = result.problems(boxes[:1] if len(set(map(id, boxes))) == 1 else boxes, max_rms=args.max_rms)
    why = None
    if problems:
        why = (
            "the fit is implausible: " + "; ".join(problems) + ". Check that the photos are given in the order of "
            "box.json's placements (one photo per placement), that box.json lists every placement the box was moved "
            "to, and its size (docs/calibration.md)"
        )
        if not args.accept_implausible:  # refused on one line: the report of a fit that is not a camera means nothing
            raise CalibrationError(why + "; nothing was written (--accept-implausible writes it anyway)")
    _print_fit(result, why)
    _write_camera_and_checks(out, shows, result, images, boxes)
    print(f"camera: {out}")
    if shows:
        print(
            f"check image{'s' if len(shows) > 1 else ''}: {', '.join(map(str, shows))} "
            "(blue: detected, green: reprojected, red: over 1 px off, yellow: box edges)"
        )
    return 0


def _fit(args):
    """The fit to ``--csv`` points or to the photos of the box; returns (result, the photos, the box of each photo)."""
    from ...camera.calibration import CalibrationBox, calibrate, calibrate_images, read_correspondences
    from ..video import read_image

    distortion = not args.no_distortion
    if args.csv:
        if args.images or args.box:
            raise CliError("give either photos with --box or --csv points, not both")
        if not args.image_size:
            raise CliError(
                "--csv needs --image-size W H, the frame size the pixels were measured in "
                "(camera.json records it, and the fit is checked against it)"
            )
        X, x = read_correspondences(args.csv)
        size = tuple(args.image_size)
        images, boxes = [], []
        result = calibrate(X, x, image_size=size, distortion=distortion)
    else:
        if not args.box:
            raise CliError("give --box BOX_FILE (from armpose-gpu calibration-target) or --csv POINTS")
        if not args.images:
            raise CliError("give at least one image of the calibration box")
        box = CalibrationBox.load(args.box)
        images = [read_image(p, strict=True) for p in args.images]  # a truncated photo is refused
        result = calibrate_images(images, box, distortion=distortion, names=[Path(p).name for p in args.images])
        boxes = box.placed() if len(box.placed()) > 1 else box.placed() * len(images)
    return result, images, boxes


def _print_fit(result, why: str | None) -> None:
    """The fit's report, its outliers and its warnings (``why``: the fit is implausible, written anyway)."""
    print(result.summary())
    if result.n_outliers:
        bad = np.flatnonzero(result.outliers)
        print(
            f"outliers (left out): points {bad.tolist()[:20]}{' ...' if len(bad) > 20 else ''} with errors "
            f"{np.round(result.errors[bad][:20], 2).tolist()} px"
        )
    if why:
        print(f"warning: {why}; written anyway (--accept-implausible)")
    for w in result.warnings:
        print(f"warning: {w}")
    if result.rms > 1.0 and not why:
        print(
            "warning: the reprojection error is large; see docs/calibration.md "
            "(focus, flat pages, the box file's placement)"
        )


def _write_camera_and_checks(out, shows, result, images, boxes) -> None:
    """camera.json and the check images: every file drawn and written to its temporary first, then all moved
    into place.
    """
    import cv2

    from ..outputs import OutputFile

    files = []
    try:
        camera_file = OutputFile(out, "-o")
        files.append(camera_file)
        result.camera.save(camera_file.open_temp())
        if shows:
            if not images:
                w, h = result.camera.image_size or (
                    int(np.ceil(result.points2d[:, 0].max())) + 1,
                    int(np.ceil(result.points2d[:, 1].max())) + 1,
                )
                images = [np.zeros((h, w, 3), np.uint8)]
            for k, (path, img) in enumerate(zip(shows, images)):
                check = OutputFile(path, "--show")
                files.append(check)
                if not cv2.imwrite(
                    str(check.open_temp()), _draw_check(img.copy(), result, k, boxes[k] if boxes else None)
                ):
                    raise CliError(f"--show {path}: OpenCV could not write the check image")
        for f in files:
            f.commit()
    finally:
        for f in files:
            f.discard()


def add_calibrate(sub) -> None:
    c = add_command(
        sub,
        "calibrate",
        "find the camera matrix C and the lens distortion from images of the calibration box "
        "(or a CSV of 3D-2D points)",
        "Detects the box's markers in each photo, fits C (3x4, world metres -> pixels) and the lens\n"
        "distortion k1 k2 p1 p2 k3, and prints the reprojection RMS, the expected error in the working\n"
        "volume and what the photos leave under-determined. Photo i shows the box at box.json's placement i.\n"
        "Refused, with nothing written: a photo that does not decode completely, a box.json that does not\n"
        "match its schema, a fit that cannot be a real camera (RMS over --max-rms, a non-positive focal\n"
        "length, the camera inside the box, ...; --accept-implausible writes it anyway). docs/calibration.md.",
        "  armpose-gpu calibrate p0.jpg p1.jpg p2.jpg p3.jpg --box calibration-box/box.json -o camera.json\n"
        "  armpose-gpu calibrate photo.png --box box.json -o camera.json --show check.png --no-distortion\n"
        "  armpose-gpu calibrate --csv points.csv --image-size 1280 720 -o camera.json",
    )
    c.add_argument(
        "images", nargs="*", help="photo(s) of the box from the fixed camera, one per placement in box.json, in order"
    )
    c.add_argument("--box", help="box.json from calibration-target")
    c.add_argument("--csv", help="instead of images: X,Y,Z,x,y correspondences measured by hand")
    c.add_argument(
        "--image-size", type=number(int, low=16, high=16384), nargs=2, metavar=("W", "H"), help="frame size for --csv"
    )
    c.add_argument("-o", "--out", required=True, help="camera.json to write")
    c.add_argument(
        "--show",
        help="write check images with each photo's detected and reprojected points: this name for "
        "one photo, NAME_0.png, NAME_1.png, ... (one per photo, in order) for several",
    )
    c.add_argument("--no-distortion", action="store_true", help="fit the paper's 3x4 C only (no lens distortion)")
    c.add_argument(
        "--max-rms", type=positive_float, default=2.0, help="refuse a fit whose reprojection RMS is above this (pixels)"
    )
    c.add_argument("--force", action="store_true", help=FORCE_HELP)
    c.add_argument(
        "--accept-implausible",
        action="store_true",
        help="write a fit that fails the plausibility checks (RMS over --max-rms, a non-positive focal length, ...)",
    )
    c.set_defaults(func=cmd_calibrate)


# -- cameras: several cameras calibrated in one world frame -----------------------------------------------------------
def _vec(v, digits: int = 3) -> str:
    return "[" + ", ".join(f"{round(float(x), digits) + 0.0:.{digits}f}" for x in v) + "]"  # no -0.000


def _deg(a: float) -> str:
    return f"{round(a, 1) + 0.0:.1f} deg"


def cmd_cameras(args) -> int:
    from ...camera.camera import Camera
    from ...camera.rig import box_agreement
    from ..video import read_image

    _check_cameras_args(args)
    cameras = [Camera.load(p) for p in args.cameras]
    box, where = _placed_box(args)
    images = [read_image(p, strict=True) for p in args.image or ()]
    names = [Path(p).name for p in args.cameras]
    # the photos are checked (sizes, markers) before anything is reported
    a = box_agreement(cameras, images, box, names=[Path(p).name for p in args.image]) if box is not None else None

    print(
        f"{len(cameras)} cameras, view 0 first (the order the multi-view Matcher takes them: "
        "ap.Matcher([camera_a, camera_b, ...], body))"
    )
    warnings = _print_places(cameras, names)
    if a is not None:
        warnings += _print_box_agreement(a, box, where, args.image, names)
    for w in warnings:
        print(f"warning: {w}")
    return 0


def _check_cameras_args(args) -> None:
    """The arguments of `cameras` that do not fit together, refused before anything is read."""
    if len(args.cameras) < 2:
        raise CliError(
            "give two or more camera files (one per camera, view 0 first); for one camera, `armpose-gpu calibrate` "
            "already reports its fit"
        )
    no_repeats("cameras", args.cameras)
    if args.image and not args.box:
        raise CliError("--image needs --box BOX_FILE, the box.json the photos' placement is described in")
    if args.box and not args.image:
        raise CliError(
            f"--box needs the photos: --image PHOTO once per camera ({len(args.cameras)}), in the cameras' order"
        )
    if args.image and len(args.image) != len(args.cameras):
        raise CliError(
            f"{len(args.image)} --image photo(s) for {len(args.cameras)} cameras: give one photo per camera, "
            "in the cameras' order, all of the same placement of the box"
        )
    if args.image:
        no_repeats("--image", args.image)


def _placed_box(args):
    """(the box at ``--placement`` of ``--box``, the words that say where it stood), or (None, None) without --box."""
    from ...camera.box import CalibrationBox

    if not args.box:
        return None, None
    placed = CalibrationBox.load(args.box).placed()
    if args.placement >= len(placed):
        raise CliError(
            f"--placement {args.placement}: {args.box} lists {len(placed)} placement(s) (0 to {len(placed) - 1})"
        )
    where = f"at placement {args.placement} of {Path(args.box).name}" if len(placed) > 1 else f"of {args.box}"
    return placed[args.placement], where


def _print_places(cameras, names) -> list[str]:
    """Where each camera stands, its pose relative to camera 0 and what of the working volume the cameras see;
    returns the warnings (a camera twice, one that sees too little)."""
    from ...camera.fit import WORKING_VOLUME
    from ...camera.rig import camera_place, volume_coverage

    seen, shared = volume_coverage(cameras)
    for k, (cam, name) in enumerate(zip(cameras, names)):
        p = camera_place(cam)
        print(
            f"camera {k} {name}: centre {_vec(p.centre)} m ({np.linalg.norm(p.centre):.2f} m from the origin, "
            f"azimuth {_deg(p.azimuth_deg)}, elevation {_deg(p.elevation_deg)}), looks along {_vec(p.direction)} "
            f"(tilted {_deg(p.down_deg)} down); sees {100 * seen[k]:.0f} % of the working volume"
        )
    warnings = _print_relative_poses(cameras, names)
    print(
        f"working volume (x {WORKING_VOLUME[0]}, y {WORKING_VOLUME[1]}, z {WORKING_VOLUME[2]} m, the arms' reach): "
        f"{100 * shared:.0f} % seen by two or more cameras"
    )
    for k, f in enumerate(seen):
        if f < 0.9:
            warnings.append(
                f"camera {k} ({names[k]}) sees only {100 * f:.0f} % of the working volume: parts of the arms' reach "
                "fall outside its frame; move it back or turn it toward the subject's waist"
            )
    return warnings


def _print_relative_poses(cameras, names) -> list[str]:
    """Each camera's pose relative to camera 0; returns a warning for each that stands within 5 cm of it."""
    from ...camera.rig import relative_pose

    print("relative to camera 0 (its axes: x right, y down, z forward):")
    warnings = []
    for k in range(1, len(cameras)):
        r = relative_pose(cameras[0], cameras[k])
        print(
            f"  camera {k} {names[k]}: baseline {r.baseline_m:.3f} m, rotation {r.rotation_deg:.1f} deg, optical axes "
            f"{r.axes_deg:.1f} deg apart; centre at {_vec(r.position)} m"
        )
        if r.baseline_m < 0.05:
            warnings.append(
                f"camera {k} ({names[k]}) stands within 5 cm of camera 0 ({r.baseline_m * 100:.1f} cm): the same "
                "camera twice? A second view gives depth only from another place"
            )
    return warnings


def _print_box_agreement(a, box, where: str, photos, names) -> list[str]:
    """The views of the box: its corners triangulated against box.json, each view's reprojection errors and
    whether the views share one world frame; returns the warning where they do not."""
    from ...camera.rig import FRAME_MM, VIEWS_PX

    print(
        f"box {where} (centre {_vec(box.centre, 2)} m, yaw "
        f"{box.yaw_deg:g} deg): {len(a.keys)} corners seen by two or more views ("
        + ", ".join(f"camera {k}: {n} found" for k, n in enumerate(a.detected))
        + ")"
    )
    print(f"  triangulated corners from their known positions: median {a.median_mm:.1f} mm, max {a.max_mm:.1f} mm")
    known = []
    for k, photo in enumerate(photos):
        rm, rx = a.view_px(k)
        km, kx = a.view_px(k, "known")
        known.append(km)
        print(
            f"  camera {k} {Path(photo).name}: triangulated corners reprojected {rm:.2f} px median, {rx:.2f} px "
            f"max; box.json's corners projected {km:.2f} px median, {kx:.2f} px max"
        )
    if a.one_world_frame:
        print(
            f"the views agree: one world frame (corners within {FRAME_MM:g} mm, views within {VIEWS_PX:g} px; "
            "photos that calibrate used agree by construction, a placement it did not use tests the frame)"
        )
        return []
    return [_not_one_frame(a, known, photos, names)]


def _not_one_frame(a, known, photos, names) -> str:
    """The warning that the cameras do not share one world frame, naming the camera to blame where one stands
    out (``known``: each view's median error of box.json's corners, in px)."""
    from ...camera.rig import FRAME_MM, VIEWS_PX

    worst = a.worst_view()
    others = [v for k, v in enumerate(known) if k != worst and np.isfinite(v)]
    culprit = ""
    if others and known[worst] > VIEWS_PX and known[worst] > 3 * max(others):
        culprit = (
            f"; camera {worst} ({names[worst]}) projects the box's corners {known[worst]:.1f} px from where "
            f"its photo {Path(photos[worst]).name} shows them, the others within {max(others):.1f} px: "
            "its photo, or the photos it was calibrated from, show the box moved"
        )
    worst_px = max(a.view_px(k)[0] for k in range(len(known)))
    return (
        f"the cameras do not share one world frame: the triangulated corners lie {a.median_mm:.1f} mm "
        f"(median; max {a.max_mm:.1f} mm) from where box.json puts them and the views disagree by up to "
        f"{worst_px:.2f} px (median; one frame: within {FRAME_MM:g} mm and {VIEWS_PX:g} px){culprit}. "
        "Photograph the same placement of the box with every camera without moving it, calibrate every "
        "camera with the same box.json (`armpose-gpu calibrate` once per camera), and check again; if "
        "every camera is off alike, check this placement's centre and yaw_deg in box.json "
        '(docs/calibration.md, "Several cameras")'
    )


def add_cameras(sub) -> None:
    c = add_command(
        sub,
        "cameras",
        "report where several calibrated cameras stand and whether they share one world frame",
        "For two or more camera files calibrated in one world frame (every camera photographed the same\n"
        "placements of the box and was calibrated with the same box.json): each camera's centre and viewing\n"
        "direction, each one's pose relative to camera 0 (baseline, rotation, angle between the optical axes)\n"
        "and how much of the arms' working volume each sees. With --box and one --image per camera (photos of\n"
        "one placement of the box, taken without moving it): the corners seen by two or more views,\n"
        "triangulated, their distance from where box.json puts them, and each view's reprojection error; a\n"
        "warning when the cameras do not share one world frame. Photos that calibrate used agree by\n"
        "construction: photograph one more placement with every camera to test the frame. Give the cameras in\n"
        "the order the multi-view Matcher takes them (view 0 first). docs/calibration.md, 'Several cameras'.",
        "  armpose-gpu cameras front.json side.json\n"
        "  armpose-gpu cameras front.json side.json --box check-box.json --image front_check.png "
        "--image side_check.png\n"
        "  armpose-gpu cameras a.json b.json c.json --box box.json --placement 3 --image a3.png --image b3.png "
        "--image c3.png",
    )
    c.add_argument("cameras", nargs="*", metavar="CAMERA.json", help="camera files from calibrate, view 0 first")
    c.add_argument("--box", help="box.json describing where the box stood in the photos")
    c.add_argument(
        "--image",
        action="append",
        metavar="PHOTO",
        help="a photo of the box by one camera: once per camera, in the cameras' order, all of one placement",
    )
    c.add_argument(
        "--placement",
        type=number(int, low=0),
        default=0,
        help="which of box.json's placements the photos show (when it lists several)",
    )
    c.set_defaults(func=cmd_cameras)
