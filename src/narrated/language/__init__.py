"""Narration understanding: tokenizer, relation vocabulary, and the utterance → `Goal` parser."""

from narrated.language.parser import BACKENDS, demonstration_goals, parse, parse_all, parse_goal
from narrated.language.tokenize import tokenize
from narrated.language.types import (
    UNSURE,
    MultipleGoalsError,
    NegatedRelationError,
    NoGoalError,
    ParsedGoal,
    ParseError,
    UnsupportedRelationError,
    UnsureParseError,
)

__all__ = [
    "BACKENDS",
    "UNSURE",
    "MultipleGoalsError",
    "NegatedRelationError",
    "NoGoalError",
    "ParseError",
    "ParsedGoal",
    "UnsupportedRelationError",
    "UnsureParseError",
    "demonstration_goals",
    "parse",
    "parse_all",
    "parse_goal",
    "tokenize",
]
