"""Tiny-budget smoke tests of the reward commands, through the CLI."""

from __future__ import annotations

import csv

from narrated.cli import main


def test_pretrain_and_finetune_commands(tmp_path, nvd_dataset):
    main(["pretrain", "--out", str(tmp_path / "pre"), "--images", "20", "--epochs", "1", "--runs",
          str(tmp_path / "runs"), "--no-progress"])
    assert (tmp_path / "pre" / "static.npz").is_file() and any((tmp_path / "runs").iterdir())
    main(["finetune", "--data", str(nvd_dataset), "--init", str(tmp_path / "pre"), "--out", str(tmp_path / "ft"),
          "--epochs", "2", "--no-progress"])
    main(["finetune", "--data", str(nvd_dataset), "--init", str(tmp_path / "pre"), "--out", str(tmp_path / "ft"),
          "--epochs", "3", "--resume", "--no-progress"])
    assert (tmp_path / "ft" / "trainer.json").is_file()


def test_benchmark_command(tmp_path, monkeypatch, nvd_dataset):
    import narrated.reward.benchmark as benchmark

    monkeypatch.setattr(benchmark, "demonstration_dataset", lambda *args: nvd_dataset)
    main(["benchmark", "rewards", "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"), "--seeds", "1",
          "--videos", "1", "--images", "20", "--per-relation", "4", "--sweep", "0.0", "--pretrain-epochs", "1",
          "--finetune-epochs", "1", "--no-figures", "--no-progress"])
    with open(tmp_path / "out" / "table.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert {row["model"] for row in rows} == set(benchmark.ROWS)
    assert (tmp_path / "out" / "table1.png").is_file() and (tmp_path / "out" / "bias_sweep.csv").is_file()
