"""serve's body fit (app.bodyfit_job): recorded from the frames the matcher takes, fitted, switched to."""

import dataclasses
import threading
import time

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.app.bodyfit_job import BodyFitJob
from armpose_gpu.app.capture import FrameSlot
from armpose_gpu.app.serve import PAGE, ServerState, views_page
from armpose_gpu.bodyfit import guided_sequence
from armpose_gpu.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer


class Playback:
    """A source that plays ``frames`` in a loop at about ``fps``, each frame taken once."""

    def __init__(self, frames, fps=30.0):
        self.frames, self.fps, self.n, self.t0 = frames, fps, 0, time.perf_counter()

    def latest(self, timeout=0.5):
        due = self.t0 + self.n / self.fps
        time.sleep(max(0.0, due - time.perf_counter()))
        slot = FrameSlot(self.frames[self.n % len(self.frames)], self.n, time.time())
        self.n += 1
        return slot


def _serve(frames, background, camera, body):
    def make_matcher(b, progress=None):
        return ap.Matcher(camera, b, working_width=320, progress=progress)

    state = ServerState(matcher_factory=lambda: make_matcher(body), capture=Playback(frames))
    state.matcher = state.matcher_factory()
    state.set_background(background)
    # a short fit (4 frames, 2 rounds): the job's steps, not the fit's accuracy (tests/bodyfit has that)
    state.body_fit = BodyFitJob(state, make_matcher, {"working_width": 320, "frames": 4, "max_rounds": 2})
    thread = threading.Thread(target=state.run_matching, daemon=True)
    thread.start()
    return state, thread


def _wait(job, timeout=300.0):
    end = time.monotonic() + timeout
    while job.running and time.monotonic() < end:
        time.sleep(0.2)
    assert not job.running, f"the body fit is still {job.phase} after {timeout:.0f} s"


def test_page_has_the_fit_body_button():
    for page in (PAGE, views_page(2)):
        assert 'id="fitbtn"' in page and "/fit-body" in page and "body.json" in page


@pytest.mark.slow
def test_serve_fits_the_body_and_switches_to_it(gpu):
    camera = default_camera((320, 240))
    body = dataclasses.replace(ap.BodyModel(), upper_arm_length=0.31, name="subject")
    scene = SceneRenderer(camera, body, seed=3)
    still = [scene.render(ap.Pose.rest().to_array()).frame]
    state, thread = _serve(still, scene.background, camera, ap.BodyModel())
    try:
        job = state.body_fit
        assert job.to_dict()["state"] == "idle"
        old = state.matcher
        # a subject standing still: refused with what is missing; the old body goes on serving
        job.start(2.0)
        with pytest.raises(ValueError, match="already recording"):
            job.start(2.0)
        _wait(job)
        status = job.to_dict()
        assert status["state"] == "failed" and "not enough motion" in status["message"], status
        assert state.matcher is old and job.body is None
        # the guided sequence: fitted, and the matcher switched to the fitted body
        state.capture.frames = [scene.render(p).frame for p in guided_sequence()[::2]]
        state.capture.n = 0
        state.capture.t0 = time.perf_counter()
        state.capture.fps = 15.0
        job.start(5.5)
        _wait(job)
        status = job.to_dict()
        assert status["state"] == "done", status
        assert status["frames"] > 20 and "upper_arm_length" in status["table"]
        assert state.matcher is not old and state.matcher.body == job.body
        assert job.body != ap.BodyModel() and job.body.name.startswith("fitted to 4 frames")
        frames_before = state.frames_processed
        end = time.monotonic() + 60
        while state.frames_processed < frames_before + 3 and time.monotonic() < end:
            time.sleep(0.1)
        assert state.frames_processed >= frames_before + 3 and state.errors == 0, state.last_error
    finally:
        state.stop.set()
        thread.join(timeout=30)


def test_fit_needs_a_background():
    state = ServerState(matcher_factory=None, capture=None)
    job = BodyFitJob(state, None)
    with pytest.raises(ValueError, match="no background yet"):
        job.start()
    assert np.isfinite(job.to_dict()["progress"])
