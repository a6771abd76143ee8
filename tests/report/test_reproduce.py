"""`narrated reproduce` at a tiny budget: every stage runs, the report is written, a re-run is cached."""

import json
from dataclasses import replace
from pathlib import Path

import pytest

from narrated.errors import ConfigError
from narrated.report import reproduce
from narrated.report.budget import DataBudget, make_budget


def tiny_budget():
    """The quick budget cut down to seconds (a budget is a plain value a test can pass in)."""
    quick = make_budget("quick")
    policies = replace(quick.policies.benchmark, obs=("object",), timesteps=60, rgb_timesteps=60, rgb_batch_size=8,
                       rgb_augment_shift=2, test_episodes=3, workers=1, curve_every=0, curve_episodes=2,
                       ablation=False)
    relations = replace(quick.relations.benchmark, relations_timesteps=60, test_episodes=1, curve_every=0)
    return replace(quick, data=DataBudget(videos=1, seeds=1),
                   rewards=replace(quick.rewards, videos=1, images=60, per_relation=8, pretrain_epochs=1,
                                   finetune_epochs=1, sweep=(0.0,)),
                   quality=replace(quick.quality, videos=1, per_relation=2, rollouts=1, splits=("seen",)),
                   policies=replace(quick.policies, benchmark=policies, instructions=("put the duck in the box",)),
                   relations=replace(quick.relations, benchmark=relations,
                                     instructions=("put the duck to the left of the book",)))


def test_reproduce_smoke(tmp_path, capsys):
    config = reproduce.Config(out=tmp_path / "out")
    budget = tiny_budget()
    reproduce.run(config, budget)
    # Standard output is not a terminal here: plain lines, one when each stage starts and one when it ends.
    out = capsys.readouterr().out
    for number, name in enumerate(reproduce.STAGES, 1):
        assert f"[narrated] stage {number}/{len(reproduce.STAGES)} {name}: 0%, started, about " in out
        assert f"[narrated] stage {number}/{len(reproduce.STAGES)} {name}: 100%, done in " in out
    index = tmp_path / "out" / "report" / "index.html"
    page = index.read_text()
    assert "Table 1" in page and "Table 2" in page and "ObjectPolicyNet" in page
    assert "Table 2b" in page and "six relations" in page and "relation_rollout_0.mp4" in page
    assert "(1 seed)" in page and "± 0.000" not in page  # a one-seed row says so instead of a zero spread
    # The reward-quality section: the benchmark's table beside the published anchors (said to be on other data),
    # the Fig. 4 line of this run's checkpoint and of the shipped one, the confusion matrices and progress curves.
    assert "Reward quality" in page and "VOC (margin)" in page and "Robometer" in page
    assert "measured on other data" in page and "HardNeg-scratch (this run): in " in page
    assert "shipped checkpoint: in " in page and "confusion_scratch.png" in page and "progress_curves.png" in page
    records = {p.parent.name: json.loads(p.read_text()) for p in (tmp_path / "out" / "stages").glob("*/stage.json")}
    assert set(records) == set(reproduce.STAGES)
    assert records["policies"]["params"]["budget"]["benchmark"]["timesteps"] == 60  # the budget it ran
    # A second run finds every stage but the report cached, and reads their results back typed.
    reproduce.run(config, budget)
    out = capsys.readouterr().out
    assert out.count(": cached, about ") == len(reproduce.STAGES) - 1 and "report: 0%, started" in out
    again = {p.parent.name: json.loads(p.read_text()) for p in (tmp_path / "out" / "stages").glob("*/stage.json")}
    assert all(again[name]["wall_s"] == records[name]["wall_s"] for name in reproduce.STAGES if name != "report")
    # Another budget is another key: the changed stage and those after it run again.
    reproduce.run(config, replace(budget, relations=replace(
        budget.relations, instructions=("put the duck to the right of the book",))))
    third = {p.parent.name: json.loads(p.read_text()) for p in (tmp_path / "out" / "stages").glob("*/stage.json")}
    assert third["relations"]["key"] != again["relations"]["key"] and third["policies"] == again["policies"]


def test_budget_flags_and_the_built_in_budgets():
    from narrated.cli import _normalise_argv

    assert _normalise_argv(["reproduce", "--quick", "--out", "x"]) == ["reproduce", "--budget", "quick", "--out", "x"]
    assert _normalise_argv(["reproduce", "--full"]) == ["reproduce", "--budget", "full"]
    assert _normalise_argv(["generate", "--quick"]) == ["generate", "--quick"]  # only reproduce has the alias
    quick, full = make_budget("quick", seed=5), make_budget("full", seed=5)
    assert quick.policies.benchmark.seeds == (5,) and full.policies.benchmark.seeds == (5, 6, 7)
    assert full.policies.benchmark.timesteps > quick.policies.benchmark.timesteps
    assert quick.relations.benchmark.task == "relations" and quick.policies.benchmark.task == "in"
    with pytest.raises(ConfigError, match="--force has unknown value"):
        reproduce.Config(force=("nope",))


def test_policy_stages_run_the_benchmark_with_the_stage_folder_detector_and_executor(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from narrated.policy import benchmark
    from narrated.report.results import RewardsResult

    seen = []
    monkeypatch.setattr(benchmark, "measure", lambda config, on_run=None: seen.append(config) or "table")
    config = reproduce.Config(out=tmp_path, executor="ray", ray_address="auto")
    stages = {stage.name: stage for stage in reproduce.build_stages(config)}
    from narrated.reward.detector import DEFAULT_CHECKPOINT

    hardneg = Path(DEFAULT_CHECKPOINT)  # a real reward checkpoint, as the rewards stage hands on
    rewards = RewardsResult([], [], "", "", "", str(hardneg))
    ctx = SimpleNamespace(folder=tmp_path / "policies", inputs={"rewards": rewards}, advance=lambda fraction: None)
    budget, shared = stages["policies"].run.args
    assert reproduce._measure(budget, shared, ctx) == "table"
    (ran,) = seen
    assert (ran.output, ran.detector) == (ctx.folder, hardneg)
    assert (ran.executor, ran.ray_address) == ("ray", "auto")
    assert ran.task == "in" and ran.seeds == (0,)
    # the executor is how the runs are placed, not what they make: it is not part of a stage's key
    local = {stage.name: stage for stage in reproduce.build_stages(reproduce.Config(out=tmp_path))}
    assert local["policies"].params == stages["policies"].params


def test_stage_lines_report_each_stage_once(capsys):
    stages = reproduce.build_stages(reproduce.Config(out=Path("unused")), tiny_budget())
    with reproduce._StageLines(stages) as lines:
        lines.on_progress("data", 0.0, 100.0)
        lines.on_progress("data", 1.0, 90.0)  # the stage's own last step ...
        lines.on_progress("data", 1.0, 90.0)  # ... and the pipeline's
        lines.on_progress("rewards", 1.0, 80.0)  # cached
        lines.on_progress("figures", 0.0, 70.0)
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("[narrated] reproduce: 7 stages (data, rewards, figures")
    assert [line.split(": ")[1].split(",")[0] for line in out[1:]] == ["0%", "100%", "cached", "0%", "0%"]
    assert out[-1].startswith("[narrated] stage 3/7 figures: 0%, done in")  # closed at the end of the run
