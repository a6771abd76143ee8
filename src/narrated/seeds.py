"""Every seed range and offset of narrated, in one place, with the counts that keep the ranges apart.

There are two seed spaces; `tests/test_seeds.py` checks that the ranges of each are disjoint for the
largest counts the commands accept (`narrated.errors.COUNT_LIMITS` and the limits below).

**Scene seeds** (``numpy.random.default_rng(seed)`` of what a scene shows):

=====================================================  ==================================================
``[0, EVAL_SEED_BASE)``                                training: `narrated generate --seed S` makes video k
                                                       from S + k (keep S + videos below EVAL_SEED_BASE);
                                                       Table 1's datasets, seed s:
                                                       ``reward_benchmark_video_seed(s) + k``; the static
                                                       pretraining sets, seed s: ``s`` (another sampler)
``[EVAL_SEED_BASE, BENCHMARK_SEED_BASE)``              evaluation videos (the score-over-time figure's);
                                                       the reward-quality benchmark's held-out videos:
                                                       ``quality_video_seed(s, k[, validation])``
``BENCHMARK_SEED_BASE + s``                            Table 1's benchmark images of seed s
``BENCHMARK_SEED_BASE + RETRIEVAL_SEED_OFFSET + s``    the retrieval figure's pool
``PROBE_SEED_BASE + s``                                the far-from-container probe
``PROBE_SEED_BASE + LARGE_IN_SMALL_OFFSET + s``        the large-in-small probe
``PROBE_SEED_BASE + NEAR_MISS_OFFSET + s``             the near-miss success-detection set
=====================================================  ==================================================

**Episode seeds** (``PlaceObjectEnv.reset(seed=...)``):

=====================================================  ==================================================
``[0, TEST_SEED_START)``                               training: env ``rank`` of run seed s is reset with
                                                       ``train_env_seed(s, rank)``, later episodes drawn
                                                       uniformly below TEST_SEED_START by its generator
``[VALIDATION_SEED_START, TEST_SEED_START)``           validation: where settings are chosen (training's
                                                       uniform draws meet a given one with probability
                                                       ~1e-5 over a few thousand episodes)
``[TEST_SEED_START, ...)``                             test: ``evaluate`` from it; ``record`` and
                                                       ``instruct`` from TEST_SEED_START + --seed
``TEST_SEED_START + ROLLOUT_RANKING_SEED_OFFSET``      the rollout-ranking benchmark's episodes of seed s:
``+ ROLLOUT_RANKING_SEED_STRIDE * s + k``              ``rollout_ranking_episode_seed(s, k)`` (above every
                                                       ``record`` / ``instruct`` seed)
=====================================================  ==================================================

**Streams**: one episode seed also seeds side draws, each its own stream ``default_rng([seed, STREAM])``.
"""

from __future__ import annotations

# ---------------------------------------------------------------------------------------------- scene seeds

#: Training videos use seeds below this; evaluation videos from it on.
EVAL_SEED_BASE = 1_000_000
#: Table 1's benchmark images of seed s are drawn from ``default_rng(BENCHMARK_SEED_BASE + s)``.
BENCHMARK_SEED_BASE = 2_000_000
#: The retrieval figure draws from ``BENCHMARK_SEED_BASE + RETRIEVAL_SEED_OFFSET + s``.
RETRIEVAL_SEED_OFFSET = 500
#: The reward detector's probes draw from ``PROBE_SEED_BASE + s`` (far) ...
PROBE_SEED_BASE = 3_000_000
#: ... and ``PROBE_SEED_BASE + LARGE_IN_SMALL_OFFSET + s`` (large subjects in small containers).
LARGE_IN_SMALL_OFFSET = 100
#: ... and ``PROBE_SEED_BASE + NEAR_MISS_OFFSET + s`` (near misses, `narrated.reward.quality.near_miss`).
NEAR_MISS_OFFSET = 200
#: Table 1's training dataset of seed s holds the videos from ``REWARD_BENCHMARK_VIDEO_STRIDE * s`` on.
REWARD_BENCHMARK_VIDEO_STRIDE = 1000
#: Most videos per seed `narrated benchmark rewards` accepts: its datasets of two seeds never share one.
MAX_BENCHMARK_VIDEOS = REWARD_BENCHMARK_VIDEO_STRIDE
#: Most seeds `narrated benchmark rewards` accepts: benchmark images stay below the retrieval figure's,
#: and its training videos below `EVAL_SEED_BASE`.
MAX_BENCHMARK_SEEDS = RETRIEVAL_SEED_OFFSET
#: The reward-quality benchmark's held-out demonstration videos of seed s: ``EVAL_SEED_BASE +
#: QUALITY_VIDEO_OFFSET + QUALITY_VIDEO_STRIDE * s + k`` (test), its validation videos (where the progress
#: head's settings are chosen) the same from ``QUALITY_VALIDATION_OFFSET``.
QUALITY_VIDEO_OFFSET, QUALITY_VALIDATION_OFFSET, QUALITY_VIDEO_STRIDE = 100_000, 200_000, 1000
#: Most seeds (and most videos per seed) the reward-quality benchmark accepts.
MAX_QUALITY_SEEDS = 100
#: Most probe seeds: the probes' ranges stay apart.
MAX_PROBE_SEEDS = LARGE_IN_SMALL_OFFSET

# ---------------------------------------------------------------------------------------------- episode seeds

#: Test episodes (`narrated.policy.evaluate`, record, instruct) from here up; training draws below it.
TEST_SEED_START = 1_000_000_000
#: Validation episodes (where settings are chosen) from here up to `TEST_SEED_START`.
VALIDATION_SEED_START = 500_000_000
#: Training env ``rank`` of run seed s is first reset with ``TRAIN_ENV_SEED_STRIDE * s + rank``.
TRAIN_ENV_SEED_STRIDE = 1000
#: The rollout-ranking benchmark's test episodes start this far above `TEST_SEED_START`: above
#: ``record`` / ``instruct``, whose ``--seed`` goes up to 2**32 - 1 (plus up to 10**6 episodes).
ROLLOUT_RANKING_SEED_OFFSET = 10_000_000_000
#: Episodes of one rollout-ranking seed (the most it draws): seed s holds ``[STRIDE * s, STRIDE * (s + 1))``.
ROLLOUT_RANKING_SEED_STRIDE = 1_000_000
#: Most rollout-ranking seeds: their episodes stay within ``10**12`` of `TEST_SEED_START`.
MAX_ROLLOUT_RANKING_SEEDS = 1_000_000

# ---------------------------------------------------------------------------------------------- streams

#: The six-relation family's episode layout: ``default_rng([episode seed, RELATION_EPISODE_STREAM])``.
RELATION_EPISODE_STREAM = 6
#: Analysis-by-synthesis placements of an episode.
SYNTHESIS_STREAM = 7
#: The narrated instruction of an episode (goal encoding "embedding").
INSTRUCTION_STREAM = 8
#: The random moves of the rollout-ranking benchmark's "partial" and "random" policies:
#: ``default_rng([episode seed, ROLLOUT_ACTION_STREAM, kind])``.
ROLLOUT_ACTION_STREAM = 9
#: Fine-tuning's narrated negatives are drawn from ``default_rng(--seed + NARRATED_NEGATIVES_OFFSET)``.
NARRATED_NEGATIVES_OFFSET = 1
#: Fine-tuning's progress head is initialised, shuffled and its negatives drawn from ``--seed + PROGRESS_OFFSET``.
PROGRESS_OFFSET = 2
#: Fine-tuning's sentence negatives (`narrated.reward.pairs.sentence_negative_pairs`) are drawn from
#: ``--seed + SENTENCE_NEGATIVES_OFFSET``.
SENTENCE_NEGATIVES_OFFSET = 3


def quality_video_seed(seed: int, video: int, validation: bool = False) -> int:
    """The scene seed of held-out video `video` of the reward-quality benchmark's seed `seed`."""
    offset = QUALITY_VALIDATION_OFFSET if validation else QUALITY_VIDEO_OFFSET
    return EVAL_SEED_BASE + offset + QUALITY_VIDEO_STRIDE * seed + video


def reward_benchmark_video_seed(seed: int) -> int:
    """The first video seed of Table 1's training dataset of benchmark seed `seed`."""
    return REWARD_BENCHMARK_VIDEO_STRIDE * seed


def train_env_seed(seed: int, rank: int = 0) -> int:
    """The first reset seed of training env `rank` of a policy run with seed `seed`."""
    return seed * TRAIN_ENV_SEED_STRIDE + rank


def rollout_ranking_episode_seed(seed: int, episode: int) -> int:
    """The episode seed of episode `episode` of the rollout-ranking benchmark's seed `seed`.

    Raises:
        ValueError: `seed` outside ``[0, MAX_ROLLOUT_RANKING_SEEDS)`` or `episode` outside
            ``[0, ROLLOUT_RANKING_SEED_STRIDE)``.
    """
    if not 0 <= seed < MAX_ROLLOUT_RANKING_SEEDS:
        raise ValueError(f"a rollout-ranking seed is in [0, {MAX_ROLLOUT_RANKING_SEEDS}), got {seed}")
    if not 0 <= episode < ROLLOUT_RANKING_SEED_STRIDE:
        raise ValueError(f"a rollout-ranking seed has at most {ROLLOUT_RANKING_SEED_STRIDE} episodes, got episode "
                         f"{episode}")
    return TEST_SEED_START + ROLLOUT_RANKING_SEED_OFFSET + ROLLOUT_RANKING_SEED_STRIDE * seed + episode
