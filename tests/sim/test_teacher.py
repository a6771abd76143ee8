import numpy as np

from narrated.sim import TabletopScene
from narrated.sim.teacher import Teacher, TeacherConfig


def test_teacher_demonstrations_end_in_the_narrated_relation():
    config = TeacherConfig(demos=(6, 6))
    with TabletopScene(image_size=(48, 48)) as scene:
        teacher = Teacher(scene, config)
        frames = list(teacher.perform(np.random.default_rng(1)))
        demos = teacher.demonstrations
        assert len(demos) == 6
        for demo in demos:
            assert demo.success, demo
            assert demo.relation in scene.relations(demo.subject_id, demo.object_id) or demo is not demos[-1]
            assert demo.utterance
        assert frames[-1].index == demos[-1].end_frame
        # Each demonstration starts where the previous one ended: consecutive frames cover the video.
        assert [d.start_frame for d in demos[1:]] == [d.end_frame + 1 for d in demos[:-1]]
        # Its last frames show the narrated relation, its first frames do not (hard negatives).
        for demo in demos:
            assert demo.relation in frames[demo.end_frame].gt_relations
            assert demo.relation not in frames[demo.start_frame].gt_relations


def test_consecutive_demonstrations_reuse_the_pair():
    config = TeacherConfig(demos=(12, 12), run_length=(3, 3))
    with TabletopScene(image_size=(32, 32)) as scene:
        teacher = Teacher(scene, config)
        for _ in teacher.perform(np.random.default_rng(2)):
            pass
        pairs = [(d.subject_id, d.object_id) for d in teacher.demonstrations]
        repeats = sum(a == b for a, b in zip(pairs, pairs[1:], strict=False))
        assert repeats >= len(pairs) // 2


def test_directional_placements_follow_the_configured_distance_and_spread():
    config = TeacherConfig(beside_distance=(0.06, 0.07), beside_spread=0.1)
    with TabletopScene(image_size=(32, 32)) as scene:
        teacher = Teacher(scene, config)
        subject, reference = scene.add_object("cube", (0.1, 0.1)), scene.add_object("box", (0.0, 0.0))
        rng = np.random.default_rng(3)
        centre = scene.centre(reference)[:2]
        offsets = []
        for relation in ("left of", "right of", "behind", "in front of"):
            for _ in range(20):
                target = teacher._sample_target(subject, reference, relation, rng)
                if target is not None:
                    offsets.append(np.asarray(target[:2]) - centre)
        distances = np.linalg.norm(offsets, axis=1)
        assert len(offsets) > 40
        # along the axis 6-7 cm, sideways at most 10 % of that
        assert distances.min() > 0.06 - 0.002 and distances.max() < 0.07 * np.hypot(1, 0.1) + 0.002
