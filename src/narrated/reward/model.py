"""The relation module (paper section 3.2): BiLSTM attention over the words -> relation embedding v_s,
a scorer on ``[v_s, f_s, f_o]`` -> score S, and a two-layer threshold head on v_s -> binary reward.

The scorer is CMN's relation module (Hu et al.), made deeper: the box pair's features go through a
two-layer MLP to a geometry code g(f_s, f_o), the relation embedding is mapped to a unit-norm weight
vector w(v_s), and ``S = w(v_s) . g(f_s, f_o)``. The language thus only chooses a direction in a
geometry space shared by all sentences, which generalises from a few hundred demonstrations where a
plain MLP on the concatenation memorises sentences (``scorer="mlp"`` keeps that variant).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import torch
from torch import nn

from narrated.config.choices import Scorer
from narrated.reward.features import feature_size


@dataclass(frozen=True)
class ModelConfig:
    """Sizes of the relation module.

    Attributes:
        vocab_size: words in the vocabulary (PAD and UNK included).
        embed_dim: word embedding size.
        hidden: BiLSTM hidden size per direction (v_s has 2 * hidden).
        scorer_hidden: width of the scorer's two hidden layers.
        threshold_hidden: width of the threshold head's hidden layer.
        with_size: spatial features include box width and height (7 per box, else 5).
        scorer: "bilinear" (CMN-style, default) or "mlp" (an MLP on the concatenation).
        word_dropout: probability that a word is replaced by UNK during training.
        relative: the geometry input also gets pairwise features computed from the two boxes
            (`relative_features`: centre and edge offsets, offsets in units of the object's size, and
            the overlap as a fraction of each box). The per-box features alone make the scorer learn
            differences of coordinates from a few hundred demonstrations; given them, it generalises.
        containment: the geometry input also gets `containment_features` (bounded overlap, gap and
            inside-ness of the subject's bottom edge, height ratio). Checkpoints without the key load
            as False.
        progress: the module has a progress head (`ProgressHead`: dense per-frame progress toward the
            sentence's goal, in [0, 1]). Checkpoints without the key load as False.
        progress_hidden: width of the progress head's hidden layers.
        word_vectors: length of the fixed pretrained vector each word also gets (`word_vectors` buffer,
            sentence-embedding vectors of the words, `narrated.reward.word_vectors`), projected and added to
            its learned embedding: words the demonstrations never use (the unseen objects' names) still
            say what kind of thing they name. 0: none (checkpoints without the key).
    """

    vocab_size: int
    embed_dim: int = 32
    hidden: int = 32
    scorer_hidden: int = 64
    threshold_hidden: int = 32
    with_size: bool = True
    scorer: Scorer = "bilinear"
    word_dropout: float = 0.3
    relative: bool = False
    containment: bool = False
    progress: bool = False
    progress_hidden: int = 64
    word_vectors: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


#: Length of `relative_features`.
RELATIVE_FEATURES = 10


def relative_features(subject: torch.Tensor, object_: torch.Tensor) -> torch.Tensor:
    """Pairwise features (N, 10) of two boxes' CMN features (N, F), F >= 4 (corners in [-1, 1] first).

    Offsets of the centres (x, y), of the bottom edges (where an object meets the table), of the top,
    left and right edges; the centre-x and bottom offsets in units of the object box's width and
    height (clipped to [-4, 4]); the intersection as a fraction of the subject's and of the object's box.
    """
    sx1, sy1, sx2, sy2 = subject[:, :4].unbind(1)
    ox1, oy1, ox2, oy2 = object_[:, :4].unbind(1)
    ow, oh = (ox2 - ox1).clamp_min(1e-3), (oy2 - oy1).clamp_min(1e-3)
    dx = (sx1 + sx2 - ox1 - ox2) / 2
    dy = (sy1 + sy2 - oy1 - oy2) / 2
    inter = (torch.minimum(sx2, ox2) - torch.maximum(sx1, ox1)).clamp_min(0) * (
        torch.minimum(sy2, oy2) - torch.maximum(sy1, oy1)).clamp_min(0)
    subject_area = ((sx2 - sx1) * (sy2 - sy1)).clamp_min(1e-6)
    return torch.stack([
        dx, dy, sy2 - oy2, sy1 - oy1, sx1 - ox1, sx2 - ox2,
        (dx / ow).clamp(-4, 4), ((sy2 - oy2) / oh).clamp(-4, 4),
        inter / subject_area, inter / (ow * oh),
    ], dim=1)


#: Length of `containment_features`.
CONTAINMENT_FEATURES = 6


def containment_features(subject: torch.Tensor, object_: torch.Tensor) -> torch.Tensor:
    """Bounded features (N, 6) of how the subject's box sits in the object's, from CMN features (N, F).

    The horizontal and the vertical overlap as fractions of the subject's width and height (in [0, 1]);
    the gap between the subject's bottom edge and the object's top edge when the subject stands above
    it, in object heights (in [0, 2]); how far the middle of the subject's bottom edge lies inside the
    object's box horizontally and vertically, in object widths / heights (in [-1, 0.5]: -1 far outside,
    0 on an edge); and the log of the subject's height over the object's (in [-2, 2]). Each one
    saturates away from the object, so a scorer given them has no reason to extrapolate "in" or "on"
    to a subject that stands ever farther away from it.
    """
    sx1, sy1, sx2, sy2 = subject[:, :4].unbind(1)
    ox1, oy1, ox2, oy2 = object_[:, :4].unbind(1)
    sw, sh = (sx2 - sx1).clamp_min(1e-3), (sy2 - sy1).clamp_min(1e-3)
    ow, oh = (ox2 - ox1).clamp_min(1e-3), (oy2 - oy1).clamp_min(1e-3)
    x_overlap = (torch.minimum(sx2, ox2) - torch.maximum(sx1, ox1)).clamp_min(0) / sw
    y_overlap = (torch.minimum(sy2, oy2) - torch.maximum(sy1, oy1)).clamp_min(0) / sh
    middle = (sx1 + sx2) / 2
    return torch.stack([
        x_overlap.clamp(0, 1), y_overlap.clamp(0, 1), ((oy1 - sy2) / oh).clamp(0, 2),
        (torch.minimum(middle - ox1, ox2 - middle) / ow).clamp(-1, 0.5),
        (torch.minimum(sy2 - oy1, oy2 - sy2) / oh).clamp(-1, 0.5),
        torch.log(sh / oh).clamp(-2, 2),
    ], dim=1)


def geometry_size(config: ModelConfig) -> int:
    """Length of the geometry input the scorer (bilinear) and the progress head read of a box pair."""
    size = 2 * feature_size(config.with_size) + (RELATIVE_FEATURES if config.relative else 0)
    return size + (CONTAINMENT_FEATURES if config.containment else 0)


class ProgressHead(nn.Module):
    """Dense progress toward a sentence's goal: ``sigmoid(w(v_s) . g(geometry) + b(v_s))`` in [0, 1].

    Its own geometry MLP g and its own maps w, b of the relation embedding v_s (which it reads, detached):
    training it leaves the score S, the threshold and so the binary reward exactly as they were.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        hidden = config.progress_hidden
        self.geometry = nn.Sequential(
            nn.Linear(geometry_size(config), hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, hidden),
        )
        self.weights = nn.Linear(2 * config.hidden, hidden)
        self.bias = nn.Linear(2 * config.hidden, 1)

    def forward(self, relation: torch.Tensor, geometry: torch.Tensor) -> torch.Tensor:
        """Progress logits (N,) of relation embeddings (N, D) and geometry inputs (N, G)."""
        relation = relation.detach()
        return (self.weights(relation) * self.geometry(geometry)).sum(dim=1) + self.bias(relation).squeeze(-1)


class RelationModule(nn.Module):
    """Scores how well a subject box and an object box show the relation a sentence describes."""

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.embedding = nn.Embedding(config.vocab_size, config.embed_dim, padding_idx=0)
        self.lstm = nn.LSTM(config.embed_dim, config.hidden, batch_first=True, bidirectional=True)
        self.attention = nn.Linear(2 * config.hidden, 1)
        if config.scorer not in ("bilinear", "mlp"):
            raise ValueError(f"scorer must be 'bilinear' or 'mlp', not {config.scorer!r}")
        geometry_in = geometry_size(config) + (0 if config.scorer == "bilinear" else 2 * config.hidden)
        self.scorer = nn.Sequential(
            nn.Linear(geometry_in, config.scorer_hidden),
            nn.ReLU(),
            nn.Linear(config.scorer_hidden, config.scorer_hidden),
            nn.ReLU(),
            nn.Linear(config.scorer_hidden, config.scorer_hidden if config.scorer == "bilinear" else 1),
        )
        self.relation_weights = nn.Linear(2 * config.hidden, config.scorer_hidden)
        self.threshold_head = nn.Sequential(
            nn.Linear(2 * config.hidden, config.threshold_hidden), nn.ReLU(), nn.Linear(config.threshold_hidden, 1)
        )
        if config.word_vectors:
            self.register_buffer("word_vectors", torch.zeros(config.vocab_size, config.word_vectors))
            self.word_projection = nn.Linear(config.word_vectors, config.embed_dim, bias=False)
        # Created last, so that a module with a progress head initialises every other layer as one without.
        self.progress_head = ProgressHead(config) if config.progress else None

    def relation_parameters(self) -> list[nn.Parameter]:
        """The parameters of the score and threshold (all but the progress head's): what the hinge trains."""
        return [p for name, p in self.named_parameters() if not name.startswith("progress_head.")]

    def add_progress_head(self, seed: int) -> None:
        """Give the module a freshly initialised progress head (seeded by `seed`, leaving the global torch
        RNG as it was), replacing any it had; every other weight is unchanged."""
        self.config = replace(self.config, progress=True)
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.progress_head = ProgressHead(self.config)

    def set_word_vectors(self, vectors: torch.Tensor) -> None:
        """Fill the fixed word vectors (vocab_size, word_vectors); rows of PAD and UNK should be zero.

        Raises:
            ValueError: the module has no word vectors, or `vectors` has another shape.
        """
        if not self.config.word_vectors:
            raise ValueError("this relation module has no word vectors")
        if tuple(vectors.shape) != tuple(self.word_vectors.shape):
            raise ValueError(f"word vectors must be {tuple(self.word_vectors.shape)}, got {tuple(vectors.shape)}")
        self.word_vectors.copy_(vectors)

    def add_words(self, vectors: torch.Tensor) -> None:
        """Know ``len(vectors)`` more words (appended ids): each gets the unknown word's learned embedding and
        its own fixed vector, so a word no sentence of training used still says what it names.

        Raises:
            ValueError: the module has no word vectors.
        """
        if not self.config.word_vectors:
            raise ValueError("this relation module has no word vectors")
        with torch.no_grad():
            unknown = self.embedding.weight[1:2].expand(len(vectors), -1)
            weight = torch.cat([self.embedding.weight, unknown])
            self.embedding = nn.Embedding.from_pretrained(weight, freeze=False, padding_idx=0)
            self.word_vectors = torch.cat([self.word_vectors, vectors.to(self.word_vectors.dtype)])
        self.config = replace(self.config, vocab_size=weight.shape[0])

    def encode(self, ids: torch.Tensor, lengths: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Relation embeddings v_s (B, 2 hidden) and attention weights (B, T) of padded word ids."""
        if self.training and self.config.word_dropout > 0:
            dropped = torch.rand(ids.shape, device=ids.device) < self.config.word_dropout
            ids = torch.where(dropped & (ids > 0), torch.ones_like(ids), ids)
        embedded = self.embedding(ids)
        if self.config.word_vectors:
            embedded = embedded + self.word_projection(self.word_vectors[ids])
        # Packed, so that the backward direction starts at each sentence's last word, not at padding.
        packed = nn.utils.rnn.pack_padded_sequence(embedded, lengths.cpu(), batch_first=True, enforce_sorted=False)
        states, _ = nn.utils.rnn.pad_packed_sequence(self.lstm(packed)[0], batch_first=True,
                                                     total_length=ids.shape[1])
        logits = self.attention(states).squeeze(-1)
        mask = torch.arange(ids.shape[1], device=ids.device)[None] < lengths[:, None]
        weights = torch.softmax(logits.masked_fill(~mask, float("-inf")), dim=1)
        return (weights.unsqueeze(-1) * states).sum(dim=1), weights

    def score_embedded(self, relation: torch.Tensor, subject: torch.Tensor, object_: torch.Tensor) -> torch.Tensor:
        """Scores S (N,) of spatial features (N, F) given relation embeddings (N, D) or one (D,) for all."""
        if relation.dim() == 1:
            relation = relation.expand(subject.shape[0], -1)
        geometry = self.geometry(subject, object_)
        if self.config.scorer == "mlp":
            return self.scorer(torch.cat([relation, geometry], dim=1)).squeeze(-1)
        weights = nn.functional.normalize(self.relation_weights(relation), dim=1)
        return (weights * self.scorer(geometry)).sum(dim=1)

    def geometry(self, subject: torch.Tensor, object_: torch.Tensor) -> torch.Tensor:
        """The geometry input (N, G) of box pairs' spatial features (N, F): both boxes' features, then the
        pairwise and containment features the config asks for."""
        parts = [subject, object_] + ([relative_features(subject, object_)] if self.config.relative else [])
        parts += [containment_features(subject, object_)] if self.config.containment else []
        return torch.cat(parts, dim=1)

    def progress_logits(self, relation: torch.Tensor, subject: torch.Tensor, object_: torch.Tensor) -> torch.Tensor:
        """Progress logits (N,) of spatial features given relation embeddings (N, D) or one (D,) for all.

        Raises:
            ValueError: the module has no progress head.
        """
        if self.progress_head is None:
            raise ValueError("this relation module has no progress head")
        if relation.dim() == 1:
            relation = relation.expand(subject.shape[0], -1)
        return self.progress_head(relation, self.geometry(subject, object_))

    def threshold(self, relation: torch.Tensor) -> torch.Tensor:
        """Predicted thresholds (B,) of relation embeddings: reward = S > threshold."""
        return self.threshold_head(relation).squeeze(-1)

    def forward(
        self, ids: torch.Tensor, lengths: torch.Tensor, subject: torch.Tensor, object_: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(scores S, thresholds) of a batch of (sentence, subject features, object features)."""
        relation, _ = self.encode(ids, lengths)
        return self.score_embedded(relation, subject, object_), self.threshold(relation)
