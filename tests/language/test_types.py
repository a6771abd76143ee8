"""The parser's shared types live below both backends, so neither imports the other to get them."""

import ast
import subprocess
import sys
from pathlib import Path

import narrated.language as language
from narrated.language import parser, spacy_backend, types

SHARED = ("ParsedGoal", "ParseError", "UnsupportedRelationError", "NegatedRelationError", "NoGoalError")


def test_shared_types_are_defined_once_in_types():
    for name in (*SHARED, "MultipleGoalsError"):
        assert getattr(language, name).__module__ == "narrated.language.types"
        assert getattr(language, name) is getattr(types, name)
    assert language.UNSURE is types.UNSURE


def _function_local_imports(module) -> list[str]:
    tree = ast.parse(Path(module.__file__).read_text(encoding="utf-8"))
    found = []
    for function in ast.walk(tree):
        if isinstance(function, ast.FunctionDef | ast.AsyncFunctionDef):
            for node in ast.walk(function):
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("narrated"):
                    found.append(f"{function.name}: from {node.module}")
    return found


def test_no_import_inside_a_function_dodges_a_circle():
    assert _function_local_imports(parser) == []
    assert _function_local_imports(spacy_backend) == []


def test_spacy_backend_imports_first_in_a_fresh_interpreter():
    # Importing either backend first must work (a circle would fail one of the two orders).
    for first in ("narrated.language.spacy_backend", "narrated.language.parser"):
        subprocess.run([sys.executable, "-c", f"import {first}"], check=True)
