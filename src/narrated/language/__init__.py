"""Narration understanding: tokenizer, relation vocabulary, and the utterance → `Goal` parser."""

from narrated.language.parser import (
    BACKENDS,
    ParsedGoal,
    ParseError,
    UnsupportedRelationError,
    parse,
    parse_goal,
)
from narrated.language.tokenize import tokenize

__all__ = [
    "BACKENDS",
    "ParseError",
    "ParsedGoal",
    "UnsupportedRelationError",
    "parse",
    "parse_goal",
    "tokenize",
]
