"""The config layer (`narrated.config`): cheap to import, checked for API callers as on the command line,
shared training settings defined once and recorded flat."""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil
import subprocess
import sys
from dataclasses import replace

import pytest

import narrated.config
from narrated.errors import ConfigError

CONFIG_MODULES = sorted(f"narrated.config.{m.name}" for m in pkgutil.iter_modules(narrated.config.__path__))


def test_config_modules_import_nothing_heavy():
    script = (
        "import importlib, sys\n"
        f"for name in {CONFIG_MODULES!r}:\n"
        "    importlib.import_module(name)\n"
        "print(sorted(m for m in ('torch', 'pybullet', 'numpy', 'gymnasium', 'pyarrow') if m in sys.modules))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
    assert result.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize(("module", "overrides", "message"), [
    ("finetune", {"mined_scope": "everywhere"}, "--mined-scope must be one of pair, reference, any; got 'everywhere'"),
    ("finetune", {"negatives": "soft"}, "--negatives must be one of hard, random"),
    ("generate", {"split": "test"}, "--split must be one of seen, unseen"),
    ("generate", {"executor": "slurm"}, "--executor must be one of local, ray"),
    ("train_policy", {"task": "stack"}, "--task must be one of in, relations"),
    ("reproduce", {"force": ("data", "nope")}, "--force has unknown value(s) nope"),
])
def test_a_literal_field_is_checked_for_api_callers(module, overrides, message):
    config_class = importlib.import_module(f"narrated.config.{module}").Config
    with pytest.raises(ConfigError) as error:
        config_class(**overrides)
    assert message in str(error.value)


def test_an_empty_tuple_of_choices_is_allowed_where_no_rule_forbids_it():
    from narrated.config.reproduce import Config

    assert Config(force=()).force == ()


def test_nested_training_settings_are_checked_and_recorded_flat():
    from narrated.config.finetune import Config as FinetuneConfig
    from narrated.config.pretrain import Config as PretrainConfig
    from narrated.config.relation_training import RelationShape, RelationTraining, flat_record

    with pytest.raises(ConfigError, match="--epochs must be at least 1"):
        PretrainConfig(train=replace(PretrainConfig.train, epochs=0))
    with pytest.raises(ConfigError, match="--embed-dim must be at least 1"):
        FinetuneConfig(model=RelationShape(embed_dim=0))
    record = flat_record(PretrainConfig(out="x"))
    leaves = {f.name for cls in (RelationTraining, RelationShape) for f in dataclasses.fields(cls)}
    assert leaves <= set(record) and "train" not in record and "model" not in record
    assert record["out"] == "x" and record["lr"] == 3e-3 and record["epochs"] == 30
    assert FinetuneConfig.train.epochs == 15 and FinetuneConfig.train.lr is None
    assert FinetuneConfig(init=None).learning_rate() == 2e-3
    assert FinetuneConfig(train=replace(FinetuneConfig.train, lr=1e-2)).learning_rate() == 1e-2


def test_train_policy_typed_dqn_settings():
    from narrated.config.train_policy import Config

    assert (Config().tau, Config().max_grad_norm, Config().torch_threads) == (1.0, 10.0, 1)  # SB3's defaults
    for overrides, message in (({"tau": 0.0}, "--tau must be in (0, 1]"), ({"torch_threads": 0}, "--torch-threads"),
                               ({"max_grad_norm": -1.0}, "--max-grad-norm must be greater than 0")):
        with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
            Config(**overrides)
    assert not any(f.name == "extra" for f in dataclasses.fields(Config))
