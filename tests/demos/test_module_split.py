"""Names that moved when modules were split are still importable from where they were."""

import pytest


def test_format_and_lerobot_keep_their_public_names():
    from narrated.demos import dataset, lerobot, lerobot_export, lerobot_ingest, video_io
    from narrated.demos import format as dataset_format

    assert dataset_format.NVDDataset is dataset.NVDDataset
    for name in ("write_video", "verify_video", "read_video_frames", "VideoError"):
        assert getattr(dataset_format, name) is getattr(video_io, name)
    assert lerobot.write_lerobot is lerobot_export.write_lerobot
    assert lerobot.export_lerobot is lerobot_export.export_lerobot
    assert lerobot.ingest_lerobot is lerobot_ingest.ingest_lerobot
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        dataset_format.nothing  # noqa: B018


def test_scene_and_generate_keep_their_public_names():
    from narrated.demos import generate, perform
    from narrated.sim import arm, render, scene

    assert scene.View is render.View and scene.boxes_from_mask is render.boxes_from_mask
    assert (scene.GRIPPER_LENGTH, scene.REST_POSITION, scene.FINGER_JOINTS) == (
        arm.GRIPPER_LENGTH, arm.REST_POSITION, arm.FINGER_JOINTS)
    assert issubclass(scene.TabletopScene, arm.KinematicArm)
    assert generate.speak_cues is perform.speak_cues and generate.video_id is perform.video_id
    assert generate.write_video_record is perform.write_video_record
