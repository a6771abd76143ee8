"""Analysis-by-synthesis goal selection: consensus of the accepted placements vs the single best score."""

from __future__ import annotations

import numpy as np
import pytest

from narrated.policy.synthesis import GoalSynthesizer


class ThresholdScorer:
    """Scores given per call; accepts scores above 0."""

    def threshold(self, sentence) -> float:
        return 0.0


def test_consensus_ignores_an_isolated_top_score():
    # five accepted placements around (0, 0), one spurious best-scoring one far away
    centres = np.array([[0.0, 0, 0], [0.01, 0, 0], [-0.01, 0, 0], [0, 0.01, 0], [0, -0.01, 0], [0.06, 0, 0]])
    scores = np.array([0.5, 0.4, 0.4, 0.4, 0.4, 0.9])
    consensus = GoalSynthesizer(ThresholdScorer(), select="consensus")
    argmax = GoalSynthesizer(ThresholdScorer(), select="argmax")
    assert argmax.choose("s", centres, scores) == 5
    chosen = consensus.choose("s", centres, scores)
    assert np.linalg.norm(centres[chosen]) <= 0.01  # one of the cluster, not the outlier


def test_consensus_without_threshold_uses_the_top_quarter():
    centres = np.array([[float(i), 0.0, 0.0] for i in range(8)])
    scores = np.arange(8, dtype=float)  # top quarter: 6 and 7, centroid 6.5
    chosen = GoalSynthesizer(object(), select="consensus").choose("s", centres, scores)
    assert chosen in (6, 7)


def test_learned_reward_is_zero_only_when_an_object_is_not_found():
    # R_d's success is False when the detector cannot find the subject or the reference, and any other
    # error of the scorer (an unparsable sentence, bad boxes) propagates instead of becoming a zero reward
    from types import SimpleNamespace

    from narrated.policy.rewards import LearnedReward
    from narrated.reward.detector import ObjectNotFoundError

    class Scorer:
        def __init__(self, error):
            self.error = error

        def reward(self, view, sentence):
            raise self.error

    scene = SimpleNamespace(render=lambda segmentation: None)
    episode = SimpleNamespace(task=SimpleNamespace(sentence="put the duck in the box"))
    reward = LearnedReward.__new__(LearnedReward)
    reward.scorer = Scorer(ObjectNotFoundError("put the duck in the box", "duck", []))
    assert reward.success(scene, episode, 0, 1) is False
    reward.scorer = Scorer(ValueError("3 subject boxes but 2 object boxes"))
    with pytest.raises(ValueError, match="subject boxes"):
        reward.success(scene, episode, 0, 1)
