"""Analysis-by-synthesis goal selection: consensus of the accepted placements vs the single best score."""

from __future__ import annotations

import numpy as np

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
