"""Rendering: the rgb_array frame's overlay, a real pygame window under Xvfb (the pole's pixels
read back from it), and Gymnasium's RecordVideo writing an mp4 with moviepy. The test command
installs pygame, moviepy and Xvfb (`SIP_REQUIRE_RENDER=1` makes their absence a failure)."""

import os
import shutil
import subprocess
import time

import gymnasium as gym
import numpy as np
import pytest

import sip_py
from sip_py import SipEnv

POLE = np.array([202, 152, 101], dtype=np.uint8)
TEXT = np.array([30, 30, 30], dtype=np.uint8)


def _need(module):
    if os.environ.get("SIP_REQUIRE_RENDER"):
        return __import__(module)
    return pytest.importorskip(module)


def test_the_frame_writes_time_angle_and_voltage_in_its_corner():
    env = SipEnv(render_mode="rgb_array")
    env.reset(seed=0)
    corner = lambda f: f[:30, :400]  # noqa: E731
    first = env.render()
    assert (corner(first) == TEXT).all(axis=-1).sum() > 100, "the overlay is drawn"
    for _ in range(10):
        env.step(np.array([2.0]))
    later = env.render()
    assert not np.array_equal(corner(first), corner(later)), "time, angle and voltage change the text"
    assert (later == POLE).all(axis=-1).sum() > 200, "the pole is drawn"


@pytest.fixture
def display():
    _need("pygame")
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    xvfb = shutil.which("Xvfb")
    if not xvfb:
        if os.environ.get("SIP_REQUIRE_RENDER"):
            pytest.fail("SIP_REQUIRE_RENDER is set but Xvfb is not installed")
        pytest.skip("Xvfb is not installed")
    proc = subprocess.Popen([xvfb, ":97", "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(0.5)
        os.environ["DISPLAY"] = ":97"
        yield ":97"
    finally:
        os.environ.pop("DISPLAY", None)
        proc.terminate()
        proc.wait(timeout=10)


@pytest.mark.parametrize("env_id", ["sip_py/QuanserSIP-v0", "sip_py/QuanserDIP-v0"])
def test_human_mode_opens_a_real_window_that_shows_the_pole(display, env_id):
    import pygame

    env = gym.make(env_id, render_mode="human")
    env.reset(seed=0)
    # The single pendulum under LQR; the double pendulum at 0 V (ten steps from near upright).
    lqr = sip_py.Controller("lqr") if env_id == "sip_py/QuanserSIP-v0" else None
    obs = None
    t0 = time.perf_counter()
    for _ in range(10):
        obs, *_ = env.step(np.array([lqr(obs) if lqr is not None and obs is not None else 0.0]))
    elapsed = time.perf_counter() - t0
    assert pygame.display.get_driver() == "x11", pygame.display.get_driver()
    assert pygame.display.get_caption()[0].endswith("pendulum")
    shot = pygame.surfarray.array3d(pygame.display.get_surface()).swapaxes(0, 1)
    assert shot.shape == (400, 600, 3)
    assert (shot == POLE).all(axis=-1).sum() > 200, "the pole's pixels are on the screen"
    assert elapsed > 0.15, "paced at the plant's 50 Hz"
    env.close()
    assert not pygame.display.get_init()


def test_record_video_writes_an_mp4(tmp_path):
    _need("moviepy")
    env = gym.wrappers.RecordVideo(SipEnv(render_mode="rgb_array", max_steps=60), str(tmp_path),
                                   episode_trigger=lambda e: True, disable_logger=True)
    env.reset(seed=0)
    for _ in range(60):
        _, _, term, trunc, _ = env.step(np.array([0.5]))
        if term or trunc:
            break
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000, videos
