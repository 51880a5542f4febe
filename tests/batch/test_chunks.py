"""Chunks (issue 20): the plan, how records join into one run, the records on disk, and frames read from the
middle of a video equal to those a reading from the start gives."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from armpose_gpu.batch.chunks import Chunk, ChunkRecord, ChunkStore, join, plan_chunks, same_state, splice
from armpose_gpu.batch.frames import read_frames

from conftest import write_video


def test_the_plan_covers_every_frame_once_and_its_last_chunk_runs_to_the_end():
    plan = plan_chunks("s", 100, 30, 5)
    assert [(c.start, c.stop) for c in plan] == [(0, 30), (30, 60), (60, None)]  # no 10-frame tail chunk
    assert [c.first for c in plan] == [0, 25, 55]
    assert [(c.start, c.stop) for c in plan_chunks("s", 120, 30, 5)][-1] == (90, None)
    assert [(c.start, c.stop) for c in plan_chunks("s", None, 30, 5)] == [(0, None)]  # count unknown
    assert [(c.start, c.stop) for c in plan_chunks("s", 20, 30, 5)] == [(0, None)]


def record(chunk, entry, states, ended=False, crc=None, exact=False):
    crc = {chunk.start + i: chunk.start + i for i in range(len(states) + 1)} if crc is None else crc
    return ChunkRecord(
        chunk, entry, [f"r{chunk.start + i}" for i in range(len(states))], states, ended, crc=crc, exact=exact
    )


def test_records_join_where_each_entry_is_its_predecessors_last_state():
    plan = plan_chunks("s", 9, 3, 2)
    a, b = np.arange(10.0), np.arange(10.0) + 1
    recs = [record(plan[0], None, [None, a, a]), record(plan[1], a, [a, b, b]), None]
    settled, state, action = join(recs)
    assert settled == 2 and same_state(state, b) and action is None
    recs[2] = record(plan[2], a, [a, a, a])  # its warm-up ended in a, the run is in b: a fix-up from b
    settled, state, action = join(recs)
    assert settled == 2 and same_state(state, b) and action == "fixup"
    fixed = splice(recs[2], ["f6"], [a], b)  # matched again from b, met the speculative state after frame 6
    assert fixed.results == ["f6", "r7", "r8"] and fixed.fixed_from == 1
    recs[2] = fixed
    assert join(recs)[0] == 3


def test_a_fix_up_that_stops_before_meeting_the_chunk_is_refused():
    chunk = plan_chunks("s", 9, 3, 2)[1]
    a, b = np.zeros(10), np.ones(10)
    with pytest.raises(ValueError, match="without meeting"):
        splice(record(chunk, a, [a, a, a]), ["f3"], [b], b)
    assert splice(record(chunk, a, [a, a, a]), ["f3", "f4", "f5"], [b, b, b], b).results == ["f3", "f4", "f5"]


def test_a_chunk_whose_frames_differ_from_its_predecessors_reading_is_read_again():
    plan = plan_chunks("s", 9, 3, 2)
    a = np.zeros(10)
    first = record(plan[0], None, [a, a, a])  # read frames 0..3 (3: the first frame after it)
    shifted = record(plan[1], a, [a, a, a], crc={i: i + 1 for i in range(1, 7)})  # a seek one frame off
    assert join([first, shifted, None])[2] == "reread"
    assert join([first, record(plan[1], a, [a, a, a]), None])[2] is None


def test_a_chunk_where_the_videos_end_closes_the_run():
    plan = plan_chunks("s", 9, 3, 0)
    a = np.zeros(10)
    recs = [record(plan[0], None, [a, a], ended=True), None, None]
    assert join(recs)[0] == 3
    # a middle chunk that ends while a later chunk has frames was cut short by its reading: read it again
    recs = [record(plan[0], None, [a, a], ended=True), record(plan[1], a, [a, a, a]), None]
    assert join(recs)[:1] == (0,) and join(recs)[2] == "reread"


def test_states_compare_bit_for_bit():
    a = np.linspace(0, 1, 10)
    assert same_state(a, a.copy()) and same_state(None, None)
    assert not same_state(a, a + np.r_[1e-12, np.zeros(9)]) and not same_state(a, None)
    assert same_state(np.full(10, np.nan), np.full(10, np.nan))  # a lost arm's NaN joins, not loops


def test_the_store_keeps_records_under_their_key(tmp_path):
    store = ChunkStore(tmp_path)
    chunk = Chunk("s", 1, 10, 20, 3)
    rec = record(chunk, None, [np.zeros(10)] * 10)
    store.save("k1", rec)
    assert store.load("k1", chunk).results == rec.results
    assert store.load("k2", chunk) is None  # another key: options or inputs changed
    path = next(tmp_path.rglob("chunk-*.pkl"))
    path.write_bytes(path.read_bytes()[:20])  # a damaged record is matched again, not trusted
    assert store.load("k1", chunk) is None
    assert not list(tmp_path.rglob("*.tmp"))


@pytest.mark.parametrize("suffix, fourcc", [(".mkv", "FFV1"), (".mp4", "mp4v"), ("", None)])
def test_frames_from_the_middle_equal_those_read_from_the_start(tmp_path, suffix, fourcc):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(40)]
    path = tmp_path / f"clip{suffix}"
    if fourcc:
        write_video(path, frames)
    else:
        path.mkdir()
        for i, f in enumerate(frames):
            cv2.imwrite(str(path / f"{i:04d}.png"), f)
    whole = list(read_frames([path], [0], 0, None))
    assert len(whole) == 40
    for first, stop in ((0, 7), (13, 29), (31, None), (38, 60)):
        part = list(read_frames([path], [0], first, stop))
        assert len(part) == len(whole[first:stop])
        assert all(np.array_equal(p, q) for p, q in zip(part, whole[first:stop])), (suffix, first)
    # two videos paired with a skip: step i is (frame i + 0, frame i + 3)
    pairs = list(read_frames([path, path], [0, 3], 5, 10))
    assert len(pairs) == 5 and np.array_equal(pairs[0][1], whole[8]) and np.array_equal(pairs[0][0], whole[5])


def test_a_frame_of_another_size_is_refused(tmp_path):
    for i, size in enumerate(((64, 48), (64, 48), (32, 24))):
        cv2.imwrite(str(tmp_path / f"{i}.png"), np.zeros((size[1], size[0], 3), np.uint8))
    with pytest.raises(ValueError, match="frame 2 is 32x24 but its camera is calibrated for 64x48"):
        list(read_frames([tmp_path], [0], 1, None, [(64, 48)]))
