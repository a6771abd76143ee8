"""Rollout videos: frames, text on them, the outcome unchanged by recording, and the mp4 on disk."""

from __future__ import annotations

import stat

import imageio.v2 as imageio
import numpy as np
import pytest

from narrated.goals import RELATIONS
from narrated.policy.envs.place import DROP_EVENT_STEPS, EPISODE_STEPS, TEST_SEED_START, PlaceObjectEnv
from narrated.policy.video import (
    BAND,
    FPS,
    HOLD_END,
    HOLD_START,
    MOVE_WORDS,
    SLOW_FALL_EVERY,
    SLOW_FALL_STEPS,
    Rollout,
    annotate,
    compose,
    outcome_line,
    record_rollout,
    save_rollout_video,
    view_extent,
    viewing_camera,
    write_video,
)

ACTIONS = [2, 3, 0, 1, 2]
SIZE = (160, 90)


def scripted(actions):
    """A policy that plays `actions` in order, whatever it observes."""
    moves = iter(actions)
    return lambda observation: next(moves)


@pytest.fixture(scope="module")
def env():
    env = PlaceObjectEnv(relations=RELATIONS)
    yield env
    env.close()


@pytest.fixture(scope="module")
def rollout(env) -> Rollout:
    return record_rollout(env, scripted(ACTIONS), TEST_SEED_START + 3, camera=viewing_camera(*SIZE),
                          frames_per_move=3)


def test_rollout_has_interpolated_moves_and_the_fall(rollout):
    moves = [c for c in rollout.captions if c.startswith("move")]
    assert rollout.captions[0] == "start"
    assert len(moves) == 3 * EPISODE_STEPS
    assert [moves.count(f"move {t}/{EPISODE_STEPS}: {MOVE_WORDS[name]}") for t, name in
            enumerate(["left", "right", "forward", "backward", "left"], start=1)] == [3] * EPISODE_STEPS
    slow, falls = rollout.captions.count("released (slow motion)"), rollout.captions.count("released")
    assert slow == SLOW_FALL_STEPS // SLOW_FALL_EVERY
    assert falls >= 2  # at least one "drop" frame after the slow part, then the "end" frame
    assert len(rollout.frames) == len(rollout.captions) == 1 + 3 * EPISODE_STEPS + slow + falls
    assert all(frame.shape == (SIZE[1], SIZE[0], 3) and frame.dtype == np.uint8 for frame in rollout.frames)
    assert rollout.actions == ACTIONS and rollout.sentence


def test_in_between_frames_differ_from_the_move_ends(rollout):
    first_move = [f for f, c in zip(rollout.frames, rollout.captions, strict=True) if c.startswith("move 1/")]
    assert not np.array_equal(first_move[0], first_move[-1])
    assert not np.array_equal(rollout.frames[0], first_move[0])


def test_the_slow_fall_is_the_fall_the_env_simulates(env):
    def falling(slow_fall: bool):
        result = record_rollout(env, scripted(ACTIONS), TEST_SEED_START + 7, camera=viewing_camera(*SIZE),
                                frames_per_move=1, slow_fall=slow_fall)
        caption = "released (slow motion)" if slow_fall else "released"
        return [f for f, c in zip(result.frames, result.captions, strict=True) if c == caption]

    env.reset(seed=TEST_SEED_START + 7)  # an env's first episode differs slightly from its replays
    real, slow = falling(False), falling(True)
    per_event = DROP_EVENT_STEPS // SLOW_FALL_EVERY
    for k in range(SLOW_FALL_STEPS // DROP_EVENT_STEPS):  # the env's drop frames every 12 steps
        assert np.array_equal(slow[(k + 1) * per_event - 1], real[k])


def test_recording_does_not_change_the_outcome():
    # two fresh envs: an env's first episode differs from a replay of it in the same env by ~1e-6 m
    seed = TEST_SEED_START + 5
    plain = PlaceObjectEnv(relations=RELATIONS)
    plain.reset(seed=seed)
    for action in ACTIONS:
        _, _, _, _, info = plain.step(action)
    recorded = PlaceObjectEnv(relations=RELATIONS)
    result = record_rollout(recorded, scripted(ACTIONS), seed, camera=viewing_camera(*SIZE), frames_per_move=4)
    assert len(result.frames) > 4 * EPISODE_STEPS and recorded.frame_hook is None
    for a, b in zip(plain.scene.pose(plain.subject), recorded.scene.pose(recorded.subject), strict=True):
        assert np.array_equal(a, b)
    assert result.success == info["is_success"] and result.info["reward_success"] == info["reward_success"]
    plain.close()
    recorded.close()


def test_viewing_camera_frames_the_workspace_and_sees_both_objects(env):
    camera = viewing_camera()
    assert camera.width % 2 == 0 and (camera.height + 2 * BAND) % 2 == 0
    pixels = camera.world_to_pixel(view_extent())
    assert (pixels >= 0).all() and (pixels[:, 0] <= camera.width).all() and (pixels[:, 1] <= camera.height).all()
    env.reset(seed=TEST_SEED_START + 3)
    view = env.scene.render(camera=viewing_camera(*SIZE))
    assert {env.subject, env.reference} <= set(view.boxes)


def test_compose_writes_text_in_the_bands_only():
    frame = np.full((SIZE[1], SIZE[0], 3), 128, dtype=np.uint8)
    blank = compose(frame)
    written = compose(frame, "put the duck inside the red box", "success")
    assert blank.shape == written.shape == (SIZE[1] + 2 * BAND, SIZE[0], 3)
    assert np.array_equal(written[BAND:-BAND], frame) and np.array_equal(blank[BAND:-BAND], frame)
    for band in (slice(0, BAND), slice(-BAND, None)):
        assert (blank[band] == blank[0, 0]).all()
        assert (written[band] != blank[band]).any()


def test_annotate_holds_the_start_and_the_outcome(rollout):
    frames = annotate(rollout, detector=True)
    hold_start, hold_end = round(HOLD_START * FPS), round(HOLD_END * FPS)
    assert len(frames) == hold_start - 1 + len(rollout.frames) + hold_end
    assert 2 <= len(frames) / FPS <= 6 or len(rollout.frames) < 60  # the test rollout has 3 frames per move
    outcome = frames[-1]
    assert all(np.array_equal(f, outcome) for f in frames[-hold_end:])
    assert not np.array_equal(outcome[-BAND:], frames[-hold_end - 1][-BAND:])  # the outcome line replaces the move
    assert not np.array_equal(annotate(rollout, detector=False)[-1][-BAND:], outcome[-BAND:])


def test_long_text_is_shrunk_then_shortened():
    from PIL import Image, ImageDraw

    from narrated.policy.video import _fit

    draw = ImageDraw.Draw(Image.new("RGB", (SIZE[0], BAND)))
    long = outcome_line(False, "unavailable (no reward detector checkpoint in checkpoints/reward; train one)")
    font, text = _fit(draw, long, SIZE[0] - 16)
    assert text.endswith("…") and draw.textlength(text, font=font) <= SIZE[0] - 16
    assert _fit(draw, "ok", SIZE[0] - 16) == (_fit(draw, "ok", SIZE[0] - 16)[0], "ok")
    assert outcome_line(True) == "success" and "not reached" in outcome_line(True, False)


def test_annotate_refuses_a_rollout_without_frames():
    with pytest.raises(ValueError, match="no frames"):
        annotate(Rollout([], [], "put the duck inside the red box"))


def test_video_decodes_with_every_frame_and_no_temporary_left(rollout, tmp_path):
    path = save_rollout_video(rollout, tmp_path / "out" / "rollout.mp4")
    expected = annotate(rollout)
    reader = imageio.get_reader(path)
    decoded = [frame for frame in reader]
    fps = reader.get_meta_data()["fps"]
    reader.close()
    assert len(decoded) == len(expected) and fps == FPS
    assert decoded[0].shape == expected[0].shape
    assert np.abs(decoded[-1].astype(int) - expected[-1]).mean() < 8  # lossy, but the same picture
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["rollout.mp4"]
    assert stat.S_IMODE(path.stat().st_mode) == 0o644  # readable by all, not a private temporary's 0600


def test_write_video_pads_odd_sizes_and_cleans_up_on_failure(tmp_path, monkeypatch):
    odd = [np.zeros((33, 45, 3), dtype=np.uint8)] * 4
    reader = imageio.get_reader(write_video(odd, tmp_path / "odd.mp4", fps=10))
    assert next(iter(reader)).shape == (34, 46, 3)
    reader.close()
    mixed = [np.zeros((32, 48, 3), dtype=np.uint8), np.zeros((64, 96, 3), dtype=np.uint8)]
    with pytest.raises(ValueError, match="one size"):
        write_video(mixed, tmp_path / "mixed.mp4")
    from narrated.demos import video_io

    def bad_encode(*args, **kwargs):  # the encoded file decodes to the wrong frame count
        raise video_io.VideoError("the encoded video has 3 frames, not 4")

    monkeypatch.setattr(video_io, "verify_video", bad_encode)
    with pytest.raises(video_io.VideoError):
        write_video(odd, tmp_path / "failed.mp4")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["odd.mp4"]
    with pytest.raises(ValueError, match=".mp4"):
        write_video(odd, tmp_path / "video.gif")


def test_fit_fov_just_frames_the_points():
    from narrated.sim.camera import Camera, fit_fov

    eye, target, points = (0.8, -0.3, 0.6), (0.0, 0.0, 0.1), view_extent()
    camera = Camera(320, 180, eye=eye, target=target, fov=fit_fov(eye, target, points, 16 / 9, margin=0.0))
    pixels = camera.world_to_pixel(points)
    assert (pixels >= -1e-6).all() and (pixels[:, 0] <= 320 + 1e-6).all() and (pixels[:, 1] <= 180 + 1e-6).all()
    distance_to_edge = np.minimum.reduce([pixels[:, 0], 320 - pixels[:, 0], pixels[:, 1], 180 - pixels[:, 1]])
    assert distance_to_edge.min() < 1e-6  # one point on the edge: no wider than needed
    with pytest.raises(ValueError, match="in front"):
        fit_fov(eye, target, [(2.0, -0.75, 1.5)], 16 / 9)


def test_pose_arm_naturally_keeps_the_fingertips_and_only_changes_the_arm(env):
    env.reset(seed=TEST_SEED_START + 3)
    env.step(1)
    scene = env.scene
    gripper, subject = scene.gripper_position(), scene.pose(env.subject)
    before = scene.render(camera=viewing_camera(*SIZE)).rgb
    with scene.snapshot():
        assert scene.pose_arm_naturally(yaw=np.pi / 2) < 1e-3
        assert np.linalg.norm(scene.gripper_position() - gripper) < 1e-3
        assert all(np.array_equal(a, b) for a, b in zip(scene.pose(env.subject), subject, strict=True))
        assert not np.array_equal(scene.render(camera=viewing_camera(*SIZE)).rgb, before)
    assert np.array_equal(scene.gripper_position(), gripper)
    assert np.array_equal(scene.render(camera=viewing_camera(*SIZE)).rgb, before)
