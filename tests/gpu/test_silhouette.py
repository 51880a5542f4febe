"""The silhouette kernel against its NumPy reference, and both against a
trimesh ray cast of the posed mesh (an independent geometry path)."""

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.gpu.shaders import check_uniform_dtype, load_source
from armpose_gpu.model.mesh import body_mesh
from armpose_gpu.model.solids import Label, capsules
from armpose_gpu.reference.silhouette import render_labels

from conftest import iou, random_poses

BODY = ap.BodyModel()
SIZE = (160, 120)
CAMERA = default_camera(SIZE)

# poses a test scene must cover: hanging, raised overhead, crossing in front,
# forearm toward the camera, behind the back
SPECIAL = np.array(
    [
        [1, 0, 0, 0, 1, 0, 0, 0, 0, 0],
        [0, 0, 0, 1, 0, 0, 0, 1, 0.2, 0.2],  # both arms straight up
        [0.7071, -0.7071, 0, 0, 0.7071, -0.7071, 0, 0, 1.5708, 1.5708],  # upper arms forward, forearms up
        [0.6533, -0.6533, -0.2706, 0.2706, 1, 0, 0, 0, 1.8, 1.5708],  # left arm across the chest
        [0.9659, 0.2588, 0, 0, 0.9659, 0.2588, 0, 0, 0.3, 0.3],  # arms swung back
    ]
)


@pytest.fixture(scope="module")
def kernel(gpu):
    from armpose_gpu.gpu.silhouette import SilhouetteKernel

    return SilhouetteKernel(gpu)


def poses():
    return np.concatenate([SPECIAL, random_poses(11, seed=7)])


def test_uniform_layout_matches_wgsl():
    from armpose_gpu.gpu.silhouette import PARAMS_DTYPE

    check_uniform_dtype(load_source("silhouette"), "Params", PARAMS_DTYPE)


def test_kernel_matches_reference(kernel):
    p = poses()
    ref = render_labels(CAMERA, BODY, p, size=SIZE)
    gpu = kernel.render(CAMERA, BODY, p, size=SIZE)
    assert gpu.shape == ref.shape == (len(p), SIZE[1], SIZE[0])
    for i in range(len(p)):
        for lab in (Label.LEFT, Label.RIGHT):
            a, b = ref[i] == lab, gpu[i] == lab
            assert iou(a, b) >= 0.999, (i, lab)
    # every label of the reference appears, the scene is not trivial
    assert set(np.unique(ref)) == {0, 1, 2, 3, 4}


def test_windows_with_offsets_and_odd_widths(kernel):
    p = poses()[:4]
    offsets = np.array([[0, 0], [37, 11], [80, 60], [5, 90]])
    size = (37, 29)  # not a multiple of the 4-pixel packing nor of the 8x8 workgroup
    ref = render_labels(CAMERA, BODY, p, size=size, offsets=offsets)
    gpu = kernel.render(CAMERA, BODY, p, size=size, offsets=offsets)
    full = render_labels(CAMERA, BODY, p, size=SIZE)
    for i, (x0, y0) in enumerate(offsets):
        crop = full[i, y0 : y0 + size[1], x0 : x0 + size[0]]
        np.testing.assert_array_equal(ref[i, : crop.shape[0], : crop.shape[1]], crop)
        assert np.mean(gpu[i] != ref[i]) < 0.002


def _mesh_labels(camera, body, pose, size):
    """Label image of a trimesh ray cast of the posed mesh (sleeve rule applied to the hit point).

    Rays are cast in the window that the mesh's own arm vertices project to
    (the rest of the image cannot hold arm pixels); pixels outside it are 0.
    """
    mesh = body_mesh(body, pose, sections=40)
    prim_of_face = mesh.metadata["face_prim"]
    caps = capsules(body, pose)[0]
    w, h = size
    arm_faces = (prim_of_face >= 1) & (prim_of_face <= 6)
    px = camera.project(mesh.vertices[np.unique(mesh.faces[arm_faces])])
    x0, y0 = np.clip(np.floor(px.min(0)).astype(int) - 2, 0, None)
    x1, y1 = np.minimum(np.ceil(px.max(0)).astype(int) + 3, [w, h])
    ww, wh = x1 - x0, y1 - y0
    dirs = camera.pixel_rays(ww, wh, x0, y0).reshape(-1, 3)
    origins = np.broadcast_to(camera.center, dirs.shape)
    # multiple_hits=False returns the first hit per ray
    locs, ray_idx, tri = mesh.ray.intersects_location(origins, dirs, multiple_hits=False)
    labels = np.zeros(ww * wh, dtype=np.uint8)
    cap_labels = [Label.FACE, Label.LEFT, Label.LEFT, Label.LEFT, Label.RIGHT, Label.RIGHT, Label.RIGHT]
    for loc, r, f in zip(locs, ray_idx, tri):
        prim = prim_of_face[f]
        if prim == 7:
            labels[r] = Label.SHIRT
        elif prim == 8:
            labels[r] = Label.FACE
        else:
            lab = cap_labels[prim]
            if caps[prim, 7] > -1e5:
                axis = caps[prim, 4:7] - caps[prim, 0:3]
                if (loc - caps[prim, 0:3]) @ axis / np.linalg.norm(axis) < caps[prim, 7]:
                    lab = Label.SHIRT
            labels[r] = lab
    out = np.zeros((h, w), dtype=np.uint8)
    out[y0:y1, x0:x1] = labels.reshape(wh, ww)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("i", range(len(SPECIAL)))
def test_kernel_and_reference_match_a_mesh_ray_cast(kernel, i):
    pose = SPECIAL[i]
    size = (640, 480)  # the working resolution: arms 15-20 px wide
    camera = default_camera(size)
    mesh = _mesh_labels(camera, BODY, pose, size)
    ref = render_labels(camera, BODY, pose, size=size)[0]
    gpu = kernel.render(camera, BODY, pose, size=size)[0]
    for lab in (Label.LEFT, Label.RIGHT):
        if (mesh == lab).sum() < 20:  # an arm hidden (behind the back)
            assert (ref == lab).sum() < 40
            continue
        assert iou(ref == lab, mesh == lab) >= 0.98, lab
        assert iou(gpu == lab, mesh == lab) >= 0.98, lab


def test_occlusion_by_torso_and_other_arm():
    # both forearms folded across the chest: the one behind is partly hidden
    cam = default_camera(SIZE)
    crossed = SPECIAL[3]
    lab = render_labels(cam, BODY, crossed, size=SIZE)[0]
    behind = render_labels(cam, BODY, np.array([[0.9659, 0.2588, 0, 0, 1, 0, 0, 0, 0.2, 0]]), size=SIZE)[0]
    assert (lab == Label.LEFT).sum() > 50
    # the left arm swung behind the back shows less skin than hanging
    rest = render_labels(cam, BODY, SPECIAL[0], size=SIZE)[0]
    assert (behind == Label.LEFT).sum() < (rest == Label.LEFT).sum()


def test_empty_batch_and_bad_size(kernel):
    with pytest.raises(ValueError, match="size must be positive"):
        kernel.render(CAMERA, BODY, SPECIAL[:1], size=(0, 10))


def test_mask_entry_point_equals_reference_labels(kernel):
    from armpose_gpu.gpu import bitmask

    p = poses()
    offsets = np.array([[i * 3, i * 2] for i in range(len(p))])
    size = (120, 100)
    sides = np.arange(len(p)) % 2
    want = np.where(sides == 0, Label.LEFT, Label.RIGHT)
    masks = bitmask.unpack(kernel.render_masks(CAMERA, BODY, p, want, size=size, offsets=offsets), size[0])
    ref = render_labels(CAMERA, BODY, p, size=size, offsets=offsets) == want[:, None, None]
    for i in range(len(p)):
        assert iou(masks[i], ref[i]) >= 0.999


def _every_tile(camera, body, rows, size, image):
    """The unculled mask entry point: every tile, every solid tested."""
    from armpose_gpu.gpu import silhouette
    from armpose_gpu.gpu.bitmask import TILE_ROWS, words_for

    n = len(rows)
    words, blocks = words_for(size[0]), -(-size[1] // TILE_ROWS)
    pose, block, word = np.indices((n, blocks, words)).reshape(3, -1)
    return np.stack([pose, word, block, np.full_like(pose, silhouette.ALL_SOLIDS)], axis=1).astype(np.uint32)


@pytest.mark.parametrize("eye", [(0.0, 0.4, 2.6), (1.6, 0.9, 2.0), (-0.6, -0.2, 1.6)], ids=["front", "45", "low"])
def test_the_mask_entry_point_culls_tiles_and_solids_without_changing_a_pixel(kernel, monkeypatch, eye):
    """mask_tiles lists only the tiles the wanted arm can reach and, per tile, the solids that can
    reach it; the masks equal those of testing every solid on every tile, bit for bit."""
    from armpose_gpu.camera.camera import Camera
    from armpose_gpu.gpu import silhouette

    size = (640, 480)
    cam = Camera.look_at(eye=eye, target=(0.0, 0.25, 0.0), image_size=size)
    p = np.concatenate([SPECIAL, random_poses(27, seed=21)])
    labels = np.where(np.arange(len(p)) % 2 == 0, Label.LEFT, Label.RIGHT)
    offsets = np.array([[60 + 7 * i, 20 + 3 * i] for i in range(len(p))])
    wsize = (300, 260)
    culled = kernel.render_masks(cam, BODY, p, labels, size=wsize, offsets=offsets)
    listed = len(kernel.last_tiles)
    partial = (kernel.last_tiles[:, 3] != silhouette.ALL_SOLIDS).mean()
    monkeypatch.setattr(silhouette, "mask_tiles", _every_tile)
    every = kernel.render_masks(cam, BODY, p, labels, size=wsize, offsets=offsets)
    np.testing.assert_array_equal(culled, every)
    assert every.any() and listed < 0.6 * len(kernel.last_tiles)  # the culling culls
    assert partial > 0.5  # most listed tiles test only some of the solids


def test_capsule_radius_bounds_every_capsule_image_and_is_tighter_than_the_sphere_bound():
    from armpose_gpu.camera.camera import Camera

    rng = np.random.default_rng(4)
    ratios = []
    for eye in [(0.0, 0.4, 2.5), (1.8, 1.0, 1.2), (-0.5, -0.3, 1.0)]:
        cam = Camera.look_at(eye=eye, target=(0.0, 0.3, 0.0), image_size=(640, 480))
        for _ in range(40):
            a = rng.uniform([-0.6, -0.3, -0.4], [0.6, 1.2, 0.4])
            b = a + rng.normal(size=3) * 0.2
            r = rng.uniform(0.02, 0.08)
            bound = float(cam.capsule_radius_px(a, b, r))
            # points on the capsule's surface: its spheres along the axis, in every direction
            t = rng.uniform(0, 1, 4000)[:, None]
            u = rng.normal(size=(4000, 3))
            pts = a + t * (b - a) + r * u / np.linalg.norm(u, axis=1, keepdims=True)
            px = cam.project(pts)
            pa, pb = cam.project(np.stack([a, b]))
            ba = pb - pa
            s = np.clip(((px - pa) @ ba) / max(ba @ ba, 1e-12), 0, 1)
            dist = np.linalg.norm(px - (pa + s[:, None] * ba), axis=1)
            assert dist.max() <= bound, (eye, dist.max(), bound)
            ratios.append(bound / cam.sphere_radius_px(np.stack([a, b]), np.array([r, r])).max())
    assert np.median(ratios) < 0.75, np.median(ratios)
    # a capsule that reaches the camera plane has no 2D bound
    cam = Camera.look_at(eye=(0.0, 0.4, 2.5), image_size=(640, 480))
    assert np.isinf(cam.capsule_radius_px(np.array([0.0, 0.4, 2.45]), np.array([0.0, 0.4, 2.0]), 0.1))
