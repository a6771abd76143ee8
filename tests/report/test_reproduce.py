"""`narrated reproduce` at a tiny budget: every stage runs, the report is written, a re-run is cached."""

import json

from narrated.report import reproduce

_real_budgets = reproduce.budgets


def _tiny_budgets(full: bool):
    budgets = _real_budgets(False)
    budgets["data"] = {"videos": 1, "seeds": 1, "image_size": 64}
    budgets["rewards"] = {"seeds": 1, "videos": 1, "images": 60, "per_relation": 8, "pretrain_epochs": 1,
                          "finetune_epochs": 1, "sweep": [0.0]}
    budgets["policies"] = {"obs": ["object"], "rewards": ["oracle", "learned"], "seeds": [0],
                           "timesteps": {"object": 60, "rgb": 60}, "rgb_batch_size": 8, "rgb_augment_shift": 2,
                           "test_episodes": 3,
                           "workers": 1, "curve_every": 0,
                           "curve_episodes": 2, "ablation": False, "instructions": ["put the duck in the box"]}
    budgets["relations"] = {**budgets["relations"], "timesteps": 60, "test_episodes": 1, "curve_every": 0,
                            "instructions": ["put the duck to the left of the book"]}
    return budgets


def test_reproduce_smoke(tmp_path, monkeypatch):
    monkeypatch.setattr(reproduce, "budgets", _tiny_budgets)
    config = reproduce.Config(out=tmp_path / "out")
    reproduce.run(config)
    index = tmp_path / "out" / "report" / "index.html"
    page = index.read_text()
    assert "Table 1" in page and "Table 2" in page and "ObjectPolicyNet" in page
    assert "Table 2b" in page and "six relations" in page and "relation_rollout_0.mp4" in page
    records = {p.parent.name: json.loads(p.read_text()) for p in (tmp_path / "out" / "stages").glob("*/stage.json")}
    assert set(records) == set(reproduce.STAGES)
    # A second run finds every stage but the report cached.
    reproduce.run(config)
    again = {p.parent.name: json.loads(p.read_text()) for p in (tmp_path / "out" / "stages").glob("*/stage.json")}
    assert all(again[name]["wall_s"] == records[name]["wall_s"] for name in reproduce.STAGES if name != "report")
