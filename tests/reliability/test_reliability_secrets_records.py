"""The policy side's records (issue 24 items 6, 13): a policy checkpoint's config.json never holds a secret, and the
resume folder train-policy swaps in follows the umask."""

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



def test_the_resume_folder_gets_the_umask_s_mode_not_0700(tmp_path):
    from narrated.folders import created_mode
    from narrated.policy.train import save_resume

    class Model:
        def save(self, path):
            path.write_bytes(b"model")

        def save_replay_buffer(self, path):
            path.write_bytes(b"buffer")

    final = save_resume(Model(), tmp_path / "run")
    assert final.stat().st_mode & 0o777 == created_mode(folder=True)
    assert (final / "model.zip").read_bytes() == b"model"
