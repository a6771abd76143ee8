"""Secrets never saved by the policy side (issue 24 item 13): a policy checkpoint's config.json."""

from __future__ import annotations

import json
from types import SimpleNamespace

import torch


def test_a_policy_checkpoint_config_masks_a_url_s_credentials(tmp_path):
    from narrated.policy.checkpoint import save_policy

    model = SimpleNamespace(q_net=torch.nn.Linear(2, 2))
    config = {"detector": "s3://alice:hunter2secret@bucket/reward", "timesteps": 10, "seed": 0}
    save_policy(model, tmp_path / "p", "object", config)
    text = (tmp_path / "p" / "config.json").read_text(encoding="utf-8")
    assert "hunter2secret" not in text and "alice" not in text
    saved = json.loads(text)["config"]
    assert saved["detector"] == "s3://***@bucket/reward" and saved["timesteps"] == 10

