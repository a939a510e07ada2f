"""The simulated camera source (onboard.sim.camera_source): its frames rendered in a child process are the frames
the same camera renders in process, bit for bit, with the same timestamps; the camera at the ground gives none; a
closed source ends its child; a child that dies is an error that says so."""

from __future__ import annotations

import numpy as np
import pytest

from onboard.sim.camera import MILD, SimCamera
from onboard.sim.camera_source import SimCameraSource
from onboard.vision.camera_files import default_camera_path, load_camera
from onboard.vision.pad import PadLayout


class _World:
    """A world that goes where it is told: ``truth_snapshot_wall()`` gives the next of ``states``."""

    def __init__(self, states: list[np.ndarray]):
        self.states, self.k = states, 0

    def truth_snapshot_wall(self):
        rb = self.states[self.k % len(self.states)]
        self.k += 1
        return 0.1 * self.k, rb.copy(), 1000.0 + self.k


def _states() -> list[np.ndarray]:
    out = []
    for k in range(6):
        rb = np.zeros(13)
        rb[0:3] = (0.2 * k, -0.1 * k, -1.5 - 0.8 * k)  # above the pad, climbing
        rb[3:6] = (0.3, 0.0, -0.2)  # moving: motion blur
        rb[6:10] = (np.cos(0.05 * k), np.sin(0.05 * k), 0.0, 0.0)
        rb[10:13] = (0.1, -0.2 * k, 0.05)
        out.append(rb)
    ground = np.zeros(13)
    ground[6], ground[2] = 1.0, 0.3  # the camera below the ground: no frame
    return out[:3] + [ground] + out[3:]


@pytest.fixture(scope="module")
def sim_camera() -> SimCamera:
    return SimCamera(load_camera(default_camera_path()), PadLayout(), pad_pos_ne_m=(0.4, -0.3))


def test_frames_rendered_in_a_child_process_are_the_in_process_frames_bit_for_bit(sim_camera):
    cam = sim_camera.camera
    # one SimCamera for both: the in-process source renders with it, the child with its own copy of it
    sources = [SimCameraSource(_World(_states()), sim_camera, 1000.0, MILD, np.random.default_rng([7, 1]),
                               in_process=in_process) for in_process in (True, False)]
    ref, child = sources
    try:
        for k in range(6):
            if k == 4:  # the pad moved (a mission laid it elsewhere): the child renders it there too
                sim_camera.pad_pos_ne_m = np.array([1.0, 0.5])
            a, b = ref.read(), child.read()
            assert (a.t_s, a.index, a.exposure_wall_s) == (b.t_s, b.index, b.exposure_wall_s)
            assert a.image.shape == (cam.height, cam.width) and a.image.std() > 5.0  # a textured frame
            assert np.array_equal(a.image, b.image), f"frame {k} differs"
        assert ref.world.k == child.world.k == 7  # both skipped the frame at the ground
    finally:
        for s in sources:
            s.close()
    assert child._renderer._proc.poll() is not None  # the child has ended
    assert child.read() is None


def test_a_rendering_process_that_dies_is_an_error_that_says_so(sim_camera):
    src = SimCameraSource(_World(_states()), sim_camera, 1000.0, MILD, np.random.default_rng(1))
    try:
        src._renderer._proc.kill()
        src._renderer._proc.wait()
        with pytest.raises(RuntimeError, match="rendering process ended"):
            src.read()
    finally:
        src.close()
