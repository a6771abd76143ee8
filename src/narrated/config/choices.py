"""The choice types of the commands' options: `Literal`s, so tyro refuses another value with the choices
listed and the type checker sees typos. ``narrated.errors.check_fields`` checks the same fields for API
callers (a dataclass does not check its types at runtime)."""

from __future__ import annotations

from typing import Literal, get_args

#: Which assets: those trained on, or those held out.
Split = Literal["seen", "unseen"]
#: What a policy observes: the object-factorized state, or the 72x72 image.
ObsMode = Literal["object", "rgb"]
#: The policy's reward: R_gt (the ground-truth rule), R_d (the learned reward detector) or R_d+progress (R_d plus
#: the gain of the detector's learned progress on every step).
RewardKind = Literal["oracle", "learned", "learned-dense"]
#: The policy's task: the paper's "in", or all six relations.
Task = Literal["in", "relations"]
#: How a multi-relation policy is told the relation.
GoalEncoding = Literal["onehot", "embedding"]
#: Fine-tuning negatives: a demonstration's first frames (HardNeg) or random static images (RandomNeg).
Negatives = Literal["hard", "random"]
#: Where narrated and mined negatives come from: the same two objects, the same kind of reference, or any.
NegativeScope = Literal["pair", "reference", "any"]
#: The relation module's scorer.
Scorer = Literal["bilinear", "mlp"]
#: The utterance parser's backend.
ParserBackend = Literal["rule", "spacy", "auto"]
PARSER_BACKENDS: tuple[str, ...] = get_args(ParserBackend)
#: The torch device a policy trains on ("auto": CUDA when torch sees a GPU, else the CPU).
Device = Literal["cpu", "cuda", "auto"]

#: How the progress head's training target of a frame is computed (`narrated.reward.progress.segment_targets`).
ProgressTarget = Literal["path", "distance"]
