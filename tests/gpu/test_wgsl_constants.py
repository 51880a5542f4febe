"""The constants a shader declares agree with the Python that packs its inputs and sizes its dispatches.

Every ``const NAME ... = value;`` and every entry point's ``@workgroup_size`` of
each shader must be in the tables below: a shader that gains a constant or an
entry point fails here until its Python counterpart is written down, so the
two cannot drift apart silently.
"""

import re
from importlib import resources

import pytest

from armpose_gpu.gpu import morphology, refine_loop, silhouette
from armpose_gpu.gpu.bitmask import TILE_ROWS
from armpose_gpu.gpu.ceiling import CopyKernel, FlopsKernel
from armpose_gpu.gpu.score import (
    BONES_LANES,
    BONES_PER_GROUP,
    GATE_AT,
    GATE_STRIDE,
    MAIN_LANES,
    MAIN_PER_GROUP,
    PAIR_SEGMENTS,
    PAIR_STRIDE,
    SKIPPED,
    ScoreKernel,
)
from armpose_gpu.gpu.shaders import load_source
from armpose_gpu.model.solids import N_CAPSULES, Label
from armpose_gpu.reference.bone import EMPTY

SHADERS = sorted(
    p.name[: -len(".wgsl")] for p in resources.files("armpose_gpu.shaders").iterdir() if p.name.endswith(".wgsl")
)

# (shader, constant) -> the Python value it must equal, or None with the reason it has none
CONSTANTS = {
    ("silhouette", "POSE_VEC4"): silhouette.POSE_VEC4,  # vec4 rows per pose that pack_poses writes
    ("silhouette", "N_CAPS"): N_CAPSULES,  # capsules per pose (model.solids)
    ("silhouette", "FAR"): None,  # the shader's "no hit" distance; the reference uses np.inf
    ("silhouette", "LABEL_BACKGROUND"): int(Label.BACKGROUND),  # the label ids of the label images
    ("silhouette", "LABEL_LEFT"): int(Label.LEFT),
    ("silhouette", "LABEL_RIGHT"): int(Label.RIGHT),
    ("silhouette", "LABEL_FACE"): int(Label.FACE),
    ("silhouette", "LABEL_SHIRT"): int(Label.SHIRT),
    ("silhouette", "SOLID_HEAD"): silhouette.SOLID_HEAD,  # a tile's solids bits that mask_tiles sets
    ("silhouette", "SOLID_BOX"): silhouette.SOLID_BOX,
    ("silhouette", "ALL_SOLIDS"): silhouette.ALL_SOLIDS,  # every capsule, the head and the box
    ("silhouette", "MASK_TILES"): silhouette.MASK_TILES,  # tiles per workgroup of mask: the dispatch's count
    ("score", "PAIR_SEGMENTS"): PAIR_SEGMENTS,  # segments of a pair (both arms' bones) that encode_bones packs
    ("score", "PAIR_STRIDE"): PAIR_STRIDE,  # table rows per pair
    ("score", "MAIN_PER_GROUP"): MAIN_PER_GROUP,  # candidates per workgroup of main: the dispatch's count
    ("score", "MAIN_LANES"): MAIN_LANES,  # lanes per candidate of main (64 / MAIN_PER_GROUP)
    ("score", "BONES_PER_GROUP"): BONES_PER_GROUP,  # poses per workgroup of bones_main: the dispatch's count
    ("score", "BONES_LANES"): BONES_LANES,  # lanes per pose of bones_main
    # main's gate is the refinement loop's state: its vec4s per arm, and the one with (start score, gate)
    ("score", "GATE_STRIDE"): refine_loop.ARM_STATE.itemsize // 16,
    ("score", "GATE_AT"): refine_loop.ARM_STATE.names.index("start"),
    ("score", "SKIPPED"): SKIPPED,  # a gated candidate's score, which the matcher tells from eq.(2)'s
    ("thin", "MAX_WORDS"): morphology.MAX_WINDOW_WORDS,  # workgroup memory per window, checked before dispatch
    ("thin", "WG"): None,  # lanes per window: checked against the shader's own @workgroup_size below
    ("grade", "TILE_H"): morphology.GRADE_TILE_H,  # rows per workgroup: the dispatch's y count
    ("grade", "MAX_ROWS"): morphology.GRADE_TILE_H
    + 2 * morphology.MAX_RADIUS,  # rows a tile reads, radius <= MAX_RADIUS
    ("refine_loop", "PER_ARM"): refine_loop.PER_ARM,  # candidates per arm and iteration, as run() sizes them
    # the starts one run refines side by side: LoopParams.vis has room for each one's arms
    ("refine_loop", "MAX_STARTS"): refine_loop.LOOP_PARAMS["vis"].shape[0] // 6,
    ("refine_loop", "EMPTY"): float(EMPTY[0]),  # a hidden link's ends, as reference.bone draws them
    # the views whose eq.(2) an arm's state keeps, as run_and_search reads them back
    ("refine_loop", "MAX_VIEW_SCORES"): refine_loop.ARM_STATE["views"].shape[0],
}


def test_gate_layout_is_the_loop_state():
    """score.py's gate constants (the no-gate buffer it writes) describe the loop's state too."""
    assert GATE_STRIDE == refine_loop.ARM_STATE.itemsize // 16
    assert GATE_AT == refine_loop.ARM_STATE.names.index("start")
    assert refine_loop.ARM_STATE["start"].shape == (4,)
    assert refine_loop.ARM_STATE["views"].shape == (refine_loop.MAX_VIEW_SCORES,)


# (shader, entry point) -> workgroup size that the wrapper's dispatch counts assume
WORKGROUPS = {
    ("silhouette", "main"): (8, 8, 1),  # (ceil(words / 8), ceil(h / 8), n): 4 pixels a lane
    ("silhouette", "mask"): (TILE_ROWS, silhouette.MASK_TILES, 1),  # ceil(tiles / MASK_TILES) groups: a lane a row
    ("thin", "main"): (32, 1, 1),  # one workgroup per window: (1, 1, n)
    ("grade", "main"): (8, 8, 1),  # one listed tile (grade_tiles) per workgroup: 32 columns x 2 halves of 16 rows
    ("score", "main"): (8, 8, 1),  # one workgroup per candidate, 64 lanes summed in workgroup memory
    ("score", "windows_main"): (8, 8, 1),
    ("score", "bones_main"): (8, 8, 1),
    ("score", "pairs_main"): (8, 8, 1),
    ("refine_loop", "perturb_main"): (64, 1, 1),  # (ceil(2 x PER_ARM x starts / 64), 1, 1): a lane a candidate
    ("refine_loop", "choose_main"): (64, 1, 1),  # (1, 1, 1): lane p for start p's two arms
    ("ceiling_flops", "main"): (64, 1, 1),  # (ceil(n / 64),)
    ("ceiling_copy", "main"): (64, 1, 1),  # (ceil(n_vec4 / 64), ...)
}

ENTRY_POINTS = {
    "silhouette": silhouette.SilhouetteKernel.entry_points,
    "thin": morphology.ThinKernel.entry_points,
    "grade": morphology.GradeKernel.entry_points,
    "score": ScoreKernel.entry_points,
    "refine_loop": refine_loop.RefineLoop.entry_points,
    "ceiling_flops": FlopsKernel.entry_points,
    "ceiling_copy": CopyKernel.entry_points,
}


def wgsl_constants(source: str) -> dict:
    """NAME -> value (int or float) of each module-scope ``const`` of a WGSL source."""
    code = re.sub(r"//[^\n]*", "", source)
    out = {}
    for name, value in re.findall(r"\bconst\s+(\w+)\s*(?::\s*[\w<>]+\s*)?=\s*([^;]+);", code):
        v = value.strip()
        out[name] = float(v.rstrip("f")) if re.search(r"[.eE]", v) else int(v.rstrip("ui"))
    return out


def workgroup_sizes(source: str) -> dict:
    """entry point -> (x, y, z) of each ``@compute @workgroup_size(...) fn``."""
    code = re.sub(r"//[^\n]*", "", source)
    out = {}
    for dims, name in re.findall(r"@workgroup_size\(([^)]*)\)\s*fn\s+(\w+)", code):
        d = [int(x.strip().rstrip("ui")) for x in dims.split(",") if x.strip()]
        out[name] = tuple(d + [1] * (3 - len(d)))
    return out


def test_the_parser_reads_the_forms_used():
    src = (
        "const A: u32 = 2000u; // note\nconst B = 3.0e38;\n// const C: u32 = 1u;\n"
        "@compute @workgroup_size(8, 4)\nfn main() {}"
    )
    assert wgsl_constants(src) == {"A": 2000, "B": 3.0e38}
    assert workgroup_sizes(src) == {"main": (8, 4, 1)}


def test_every_shader_is_covered():
    assert set(SHADERS) == set(ENTRY_POINTS)


@pytest.mark.parametrize("shader", SHADERS)
def test_constants_match_python(shader):
    found = wgsl_constants(load_source(shader))
    known = {name for (s, name) in CONSTANTS if s == shader}
    assert set(found) <= known, (
        f"{shader}.wgsl declares {sorted(set(found) - known)}: add them to CONSTANTS with their Python counterpart"
    )
    assert known <= set(found), f"{shader}.wgsl no longer declares {sorted(known - set(found))}"
    for name, value in found.items():
        want = CONSTANTS[(shader, name)]
        if want is not None:
            assert value == want, f"{shader}.wgsl {name} = {value}, Python says {want}"


@pytest.mark.parametrize("shader", SHADERS)
def test_workgroup_sizes_match_the_dispatches(shader):
    sizes = workgroup_sizes(load_source(shader))
    assert set(sizes) == set(ENTRY_POINTS[shader]), "the wrapper's entry_points and the shader's differ"
    for entry, size in sizes.items():
        assert (shader, entry) in WORKGROUPS, f"{shader}.wgsl {entry}: add its workgroup size to WORKGROUPS"
        assert size == WORKGROUPS[(shader, entry)], (shader, entry, size)
        assert size[0] * size[1] * size[2] <= 256  # WebGPU's default maxComputeInvocationsPerWorkgroup


def test_thin_lanes_are_its_workgroup():
    assert wgsl_constants(load_source("thin"))["WG"] == workgroup_sizes(load_source("thin"))["main"][0]


def test_the_silhouette_shader_writes_labels_only_through_its_named_constants():
    # the ids are consts checked above; the functions that choose a label use only those names
    src = load_source("silhouette")
    for fn in ("fn cap_label", "fn label_at"):
        body = src[src.index(fn) : src.index("\n}\n", src.index(fn))]
        assert not re.search(r"(return|label =) \d+u;", body), f"{fn} writes a label id as a number literal"
    # capsule 0 (neck) is face, 1..3 the left arm, 4..6 the right (model.solids.CAPSULE_LABELS)
    from armpose_gpu.model.solids import CAPSULE_LABELS

    body = src[src.index("fn cap_label") : src.index("fn label_at")]
    names = {"LABEL_FACE": Label.FACE, "LABEL_LEFT": Label.LEFT, "LABEL_RIGHT": Label.RIGHT}
    assert [names[n] for n in re.findall(r"return (LABEL_\w+);", body)] == [
        CAPSULE_LABELS[0],
        CAPSULE_LABELS[1],
        CAPSULE_LABELS[4],
    ]
