"""Cache keys follow the settings and the code: editing what makes a cached thing makes it again."""

import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from narrated import cachekeys
from narrated.report.stages import Stage, stage_key
from narrated.reward.benchmark import DATASET_BUILDERS, cache_tag, image_file


@pytest.fixture
def copy(tmp_path, monkeypatch):
    """A copy of the package's source that the digests read instead of the real one."""
    shutil.copytree(cachekeys.SOURCE_ROOT / "narrated", tmp_path / "narrated",
                    ignore=shutil.ignore_patterns("__pycache__", "*.safetensors"))
    monkeypatch.setattr(cachekeys, "SOURCE_ROOT", tmp_path)
    return tmp_path


def _edit(copy: Path, module: str) -> None:
    path = copy.joinpath(*module.split(".")).with_suffix(".py")
    path.write_text(path.read_text() + "\n# edited\n")


def test_a_stage_key_follows_its_sources(copy):
    stage = Stage("s", lambda ctx: {}, {"x": 1}, sources=("narrated.goals",))
    plain = replace(stage, sources=())
    before, before_plain = stage_key(stage, {}, "0.1.0"), stage_key(plain, {}, "0.1.0")
    assert stage_key(stage, {}, "0.1.0") == before  # stable
    _edit(copy, "narrated.goals")
    assert stage_key(stage, {}, "0.1.0") != before  # its code changed: run it again
    assert stage_key(plain, {}, "0.1.0") == before_plain  # a test's lambda reaches no narrated code


def test_dataset_and_image_caches_follow_their_settings_and_code(copy):
    tag = cache_tag({"videos": 14}, DATASET_BUILDERS)
    assert cache_tag({"videos": 15}, DATASET_BUILDERS) != tag
    file = image_file(Path("c"), "static_100_bias0.8_seed0")
    assert file.name.startswith("static_100_bias0.8_seed0_") and file.suffix == ".npz"
    _edit(copy, "narrated.sim.scene")
    assert cache_tag({"videos": 14}, DATASET_BUILDERS) != tag
    assert image_file(Path("c"), "static_100_bias0.8_seed0") != file


def test_a_dataset_follows_the_modules_that_write_its_files(copy):
    """The generator's own module and the ones it reaches through imports (the old hand list missed these)."""
    tag = cache_tag({"videos": 14}, DATASET_BUILDERS)
    for module in ("narrated.demos.perform", "narrated.demos.video_io"):
        _edit(copy, module)
        assert cache_tag({"videos": 14}, DATASET_BUILDERS) != tag
        tag = cache_tag({"videos": 14}, DATASET_BUILDERS)
    _edit(copy, "narrated.report.summary")  # the page is not part of making a dataset
    assert cache_tag({"videos": 14}, DATASET_BUILDERS) == tag


def test_code_digest_is_order_free_and_reads_functions_and_modules():
    assert cachekeys.code_digest("narrated.goals") != cachekeys.code_digest("narrated.sim")
    assert cachekeys.code_digest("narrated.sim", "narrated.goals") == cachekeys.code_digest("narrated.goals",
                                                                                              "narrated.sim")
    assert "narrated.demos.perform" in cachekeys.code_modules(*DATASET_BUILDERS)
    assert cachekeys.entry_name(cache_tag) == "narrated.reward.benchmark:cache_tag"


def test_an_entry_function_counts_its_own_text_and_what_it_names_not_its_whole_module(tmp_path):
    package = tmp_path / "narrated"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "low.py").write_text("VALUE = 1\n")
    (package / "other.py").write_text("")
    (package / "envs.py").write_text('ENTRY = "narrated.other:Thing"\n')
    runner = """from __future__ import annotations

from narrated import envs
from narrated.low import VALUE
from narrated.other import Thing

LIMIT = VALUE + 1


def first(x: Thing) -> int:
    return helper() + LIMIT


def helper():
    return 2


def second():
    from narrated import envs

    return envs
"""
    (package / "runner.py").write_text(runner)
    modules = {name: cachekeys.code_modules(f"narrated.runner:{name}", root=tmp_path) for name in ("first", "second")}
    # first names LIMIT (which reads narrated.low) and helper; Thing only in an annotation, never evaluated.
    assert modules["first"] == {"narrated", "narrated.low"}
    # second imports envs inside the function; envs names narrated.other in a string (a Gymnasium entry point).
    assert modules["second"] == {"narrated", "narrated.envs", "narrated.other"}
    before = cachekeys.code_digest("narrated.runner:first", root=tmp_path)
    (package / "runner.py").write_text(runner.replace("return 2", "return 3"))
    assert cachekeys.code_digest("narrated.runner:first", root=tmp_path) != before  # helper's text changed
    (package / "runner.py").write_text(runner + "\n\ndef third():\n    return 4\n")
    assert cachekeys.code_digest("narrated.runner:first", root=tmp_path) == before  # not first's code


def test_files_digest_follows_the_bytes_and_names_of_the_files(tmp_path):
    (tmp_path / "model.safetensors").write_bytes(b"weights")
    before = cachekeys.files_digest(tmp_path)
    assert cachekeys.files_digest(tmp_path) == before
    (tmp_path / "model.safetensors").write_bytes(b"retrained")
    assert cachekeys.files_digest(tmp_path) != before
    (tmp_path / "model.safetensors").write_bytes(b"weights")
    assert cachekeys.files_digest(tmp_path) == before
    (tmp_path / "model.safetensors").rename(tmp_path / "other.safetensors")
    assert cachekeys.files_digest(tmp_path) != before
