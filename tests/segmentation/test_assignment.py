"""Which region is the face, the left arm and the right arm, on synthetic blobs around the projected body."""

import numpy as np
from synthetic_regions import bar, box, ellipse, projected_body, region

from armpose_gpu.segmentation import SegmentationConfig, Status
from armpose_gpu.segmentation.assignment import assign_regions, face_holds_arm, find_face, take_face_away

VIEW = projected_body()
CONFIG = SegmentationConfig()
# the default body seen at 640x480: head near (320, 185), left shoulder near (366, 240), right near (273, 240)
FACE = ellipse(*VIEW.head_px, 22, 30)
LEFT_ARM = box(380, 250, 400, 380)  # hanging beside the left shoulder (the image's right)
RIGHT_ARM = box(240, 250, 260, 380)


def test_three_blobs_are_the_face_the_left_arm_and_the_right_arm():
    face, left, right = region(FACE), region(LEFT_ARM), region(RIGHT_ARM)
    a = assign_regions([right, face, left], VIEW, CONFIG)
    assert a.face is face
    assert a.status == [Status.FOUND, Status.FOUND] and a.regions[0] is left and a.regions[1] is right
    assert find_face([left, right], VIEW) is None  # no region at the head
    assert not face_holds_arm(face, VIEW, CONFIG)


def test_no_region_near_a_shoulder_is_missing():
    a = assign_regions([region(FACE), region(LEFT_ARM), region(box(100, 420, 140, 460))], VIEW, CONFIG)
    assert a.status == [Status.FOUND, Status.MISSING] and a.regions[1] is None
    a = assign_regions([], VIEW, CONFIG)
    assert a.face is None and a.status == [Status.MISSING, Status.MISSING] and a.regions == [None, None]


def test_a_speck_at_the_shoulder_loses_to_the_larger_arm_a_little_farther():
    speck, arm = region(box(364, 230, 369, 235)), region(box(386, 250, 406, 380))
    a = assign_regions([region(FACE), speck, arm, region(RIGHT_ARM)], VIEW, CONFIG)
    assert a.regions[0] is arm
    # by distance alone the speck would win: the size weight is what decides
    a = assign_regions([region(FACE), speck, arm, region(RIGHT_ARM)], VIEW, SegmentationConfig(size_weight=0.0))
    assert a.regions[0] is speck


def test_one_region_nearest_to_both_shoulders_is_both_arms_merged():
    bar = region(box(250, 250, 390, 270))  # the forearms across the chest, hands touching
    speck = region(box(250, 300, 260, 310))  # too small to be an arm
    a = assign_regions([region(FACE), bar, speck], VIEW, CONFIG)
    assert a.status == [Status.MERGED, Status.MERGED] and a.regions[0] is a.regions[1] is bar


def test_another_region_large_enough_takes_one_side_of_the_shared_one():
    bar, arm = region(box(250, 250, 390, 270)), region(box(230, 280, 250, 400))
    a = assign_regions([region(FACE), bar, arm], VIEW, CONFIG)
    assert a.status == [Status.FOUND, Status.FOUND] and a.regions[0] is bar and a.regions[1] is arm


def test_an_arm_raised_to_the_face_is_merged_with_it_and_given_its_part_outside_the_face():
    face_and_arm = region(ellipse(*VIEW.head_px, 22, 30, box(348, 195, 420, 215)))
    right = region(RIGHT_ARM)
    assert face_holds_arm(face_and_arm, VIEW, CONFIG)
    a = assign_regions([face_and_arm, right], VIEW, CONFIG)
    assert a.face is face_and_arm
    assert a.status == [Status.MERGED, Status.FOUND] and a.regions[0] is face_and_arm and a.regions[1] is right
    arm_regions, best_effort = take_face_away(a, VIEW)
    assert best_effort == [True, False] and arm_regions[1] is right
    part = arm_regions[0]
    assert part.bbox[0] >= 340 and part.bbox[1] >= 195 and part.area < face_and_arm.area
    assert a.regions[0] is face_and_arm  # the assignment itself is left as it was


def test_assignment_is_independent_of_the_regions_order():
    regs = [region(FACE), region(LEFT_ARM), region(RIGHT_ARM)]
    a, b = assign_regions(regs, VIEW, CONFIG), assign_regions(regs[::-1], VIEW, CONFIG)
    assert a.status == b.status and all(x is y for x, y in zip(a.regions, b.regions)) and a.face is b.face
    assert np.allclose(a.regions[0].cog, [389.5, 314.5])


def test_the_face_holding_one_arm_does_not_take_the_other_arm_whose_skin_is_farther_than_the_face():
    # a view from the side: the face lies near the far shoulder, nearer than that arm's skin (a long
    # sleeve); what counts for the face region is the arm it holds, its skin outside the expected face
    face_and_arm = region(ellipse(*VIEW.head_px, 22, 30, box(348, 195, 420, 215)))
    right = region(box(235, 290, 255, 400))
    assert face_and_arm.distance_to(VIEW.shoulder_px[1]) < right.distance_to(VIEW.shoulder_px[1]) < VIEW.reach_px[1]
    a = assign_regions([face_and_arm, right], VIEW, CONFIG)
    assert a.status == [Status.MERGED, Status.FOUND] and a.regions[0] is face_and_arm and a.regions[1] is right


NECK = box(312, 200, 328, 250)


def test_a_hand_on_the_other_shoulder_leaves_the_arm_under_it_its_own_region():
    # the left forearm up across the chest, its hand at the right shoulder touching the neck: the face
    # region's skin lies nearer to both shoulders than the right arm's (raised, its skin past the sleeve);
    # before, both arms were MERGED with the face and the raised arm's region left unused
    face_and_arm = region(bar((375, 300), (282, 244), 16, ellipse(*VIEW.head_px, 22, 30, NECK.copy())))
    raised = region(bar((262, 224), (150, 110), 16))
    assert face_and_arm.distance_to(VIEW.shoulder_px[1]) < raised.distance_to(VIEW.shoulder_px[1])  # the case
    a = assign_regions([face_and_arm, raised], VIEW, CONFIG)
    assert a.status == [Status.MERGED, Status.FOUND] and a.regions[0] is face_and_arm and a.regions[1] is raised
    # the right forearm up to the left shoulder, the right upper arm's skin a speck beside the torso, the left
    # arm hanging with its forearm across the belly: the left arm keeps its own region, the face holds the
    # right arm even where the speck lies nearer to the right shoulder (before: the left arm on the face)
    face_and_arm = region(bar((290, 300), (356, 246), 16, ellipse(*VIEW.head_px, 22, 30, NECK.copy())))
    speck = region(box(264, 258, 274, 276))
    left = region(bar((396, 330), (325, 362), 16, box(380, 252, 398, 332)))
    assert face_and_arm.distance_to(VIEW.shoulder_px[0]) < left.distance_to(VIEW.shoulder_px[0])  # the case
    assert speck.area < CONFIG.split_area_fraction * VIEW.arm_area_px
    assert speck.distance_to(VIEW.shoulder_px[1]) < VIEW.without_face(face_and_arm).distance_to(VIEW.shoulder_px[1])
    a = assign_regions([face_and_arm, speck, left], VIEW, CONFIG)
    assert a.status == [Status.FOUND, Status.MERGED] and a.regions[0] is left and a.regions[1] is face_and_arm


def test_a_hand_on_its_own_face_keeps_its_arm_where_a_piece_of_it_lies_apart():
    # the left forearm raised to the face (and the neck), a piece of the left upper arm's skin apart from it,
    # the right arm a speck: the piece is no whole arm, so the face region's arm stays the left one (taking
    # the piece for the left arm gave the left forearm to the right arm)
    face_and_arm = region(ellipse(*VIEW.head_px, 22, 30, box(348, 195, 420, 215, NECK.copy())))
    piece, speck = region(box(385, 275, 400, 300)), region(box(264, 258, 274, 276))
    assert CONFIG.split_area_fraction * VIEW.arm_area_px < piece.area < 0.5 * VIEW.arm_area_px
    a = assign_regions([face_and_arm, piece, speck], VIEW, CONFIG)
    assert a.status == [Status.MERGED, Status.FOUND] and a.regions[0] is face_and_arm and a.regions[1] is speck
