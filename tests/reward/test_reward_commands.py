"""Tiny-budget smoke tests of the reward commands, through the CLI."""

from __future__ import annotations

import csv

import torch

from narrated.cli import main
from narrated.reward.checkpoint import load_checkpoint


def test_pretrain_and_finetune_commands(tmp_path, nvd_dataset, monkeypatch):
    import narrated.reward.finetune as finetune_module

    epochs, real_train = [], finetune_module.train

    def counting_train(*args, on_epoch, **kwargs):  # records which epochs each run trains
        return real_train(*args, on_epoch=lambda epoch, metrics: (epochs.append(epoch), on_epoch(epoch, metrics)),
                          **kwargs)

    monkeypatch.setattr(finetune_module, "train", counting_train)
    main(["pretrain", "--out", str(tmp_path / "pre"), "--images", "20", "--epochs", "1", "--runs",
          str(tmp_path / "runs"), "--no-progress"])
    assert (tmp_path / "pre" / "static.npz").is_file() and any((tmp_path / "runs").iterdir())
    finetune = ["finetune", "--data", str(nvd_dataset), "--init", str(tmp_path / "pre"), "--no-progress"]
    main([*finetune, "--out", str(tmp_path / "ft"), "--epochs", "2"])
    main([*finetune, "--out", str(tmp_path / "ft"), "--epochs", "3", "--resume"])
    main([*finetune, "--out", str(tmp_path / "straight"), "--epochs", "3"])
    assert len(epochs) == 2 + 1 + 3  # the resumed run trained only the epoch left
    resumed, _, record = load_checkpoint(tmp_path / "ft")
    straight, _, _ = load_checkpoint(tmp_path / "straight")
    assert record["training"]["epochs_done"] == 3
    for (name, a), (_, b) in zip(straight.state_dict().items(), resumed.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=name)  # resumed = uninterrupted, to the bit


def test_benchmark_command(tmp_path, monkeypatch, nvd_dataset):
    import narrated.reward.benchmark as benchmark

    monkeypatch.setattr(benchmark, "demonstration_dataset", lambda *args: nvd_dataset)
    main(["benchmark", "rewards", "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "cache"), "--seeds", "1",
          "--videos", "1", "--images", "20", "--per-relation", "4", "--sweep", "0.0", "--pretrain-epochs", "1",
          "--finetune-epochs", "1", "--no-figures", "--no-progress"])
    with open(tmp_path / "out" / "table.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert {row["model"] for row in rows} == set(benchmark.ROWS)
    assert all(0.0 <= float(row["mean"]) <= 1.0 for row in rows)
    rule = {(row["split"], row["relation"]): float(row["mean"]) for row in rows if row["model"] == "Rule (2D boxes)"}
    assert rule[("seen", "avg")] >= 0.9 and rule[("unseen", "avg")] >= 0.9  # the training-free ceiling row
    assert (tmp_path / "out" / "table1.png").is_file() and (tmp_path / "out" / "bias_sweep.csv").is_file()


def test_plot_command_draws_the_three_figures(tmp_path, nvd_dataset, tiny_checkpoint, capsys):
    import matplotlib.image

    out = tmp_path / "figures"
    main(["plot", "--pretrained", str(tiny_checkpoint), "--data", str(nvd_dataset), "--out", str(out)])
    printed = capsys.readouterr().out.split()
    names = ("retrieval.png", "attention.png", "score_over_time.png")
    assert printed == [str(out / name) for name in names]
    for name in names:
        image = matplotlib.image.imread(out / name)
        assert image.ndim == 3 and min(image.shape[:2]) > 200 and image.std() > 0.01, name  # a drawn figure
