"""Datasets and checkpoints read from (and checkpoints written to) an S3 server (moto, on 127.0.0.1).

`narrated.staging.fetch` copies a store folder into the local cache once, again only when the store's files
change, never leaving a half copy that looks complete; `staged` + `publish` write a command's checkpoint
locally and upload it. The commands read and write through them: the same bytes as with local folders.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest
from scaling_helpers import free_port

from narrated.cli import main
from narrated.errors import PathError
from narrated.staging import fetch, publish, staged
from narrated.storage import Store, parse_options


@pytest.fixture
def store_env(s3_server, tmp_path, monkeypatch):
    """The S3 server's options in $NARRATED_STORAGE_OPTIONS and a fresh $NARRATED_CACHE; yields the cache."""
    monkeypatch.setenv("NARRATED_STORAGE_OPTIONS", s3_server["options"])
    monkeypatch.setenv("NARRATED_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _bytes(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _url(s3_server, name: str) -> str:
    return f"s3://{s3_server['bucket']}/{name}"


def test_fetch_copies_once_then_again_when_the_store_changes(s3_server, store_env, local_reference, monkeypatch):
    url = _url(s3_server, "fetched/nvd")
    assert publish(local_reference, url) == len(_bytes(local_reference))
    store = Store(url, parse_options(s3_server["options"]))
    store.fs.pipe_file(store.path("videos/.killed.mp4.tmp-dead"), b"partial")  # a killed upload's key
    first = fetch(url)
    assert _bytes(first) == _bytes(local_reference)  # the temporary key is not copied
    with monkeypatch.context() as patch:  # unchanged store: the copy is used, nothing downloaded
        patch.setattr(Store, "get", lambda *a: pytest.fail("downloaded an unchanged folder again"))
        assert fetch(url) == first
    store.fs.pipe_file(store.path("meta/info.json"), b'{"changed": true}')
    second = fetch(url)
    assert second != first and not first.exists()  # a new copy; the old one removed
    assert (second / "meta" / "info.json").read_bytes() == b'{"changed": true}'
    assert fetch(local_reference) == local_reference and fetch(None) is None  # local paths as they are


def test_a_failed_or_killed_download_leaves_no_folder_that_looks_complete(s3_server, store_env, local_reference,
                                                                          monkeypatch):
    url = _url(s3_server, "killed/nvd")
    publish(local_reference, url)
    calls = {"n": 0}
    real_get = Store.get

    def dying_get(self, rel, local):
        calls["n"] += 1
        if calls["n"] == 3:
            raise ConnectionResetError("the network went away")
        real_get(self, rel, local)

    with monkeypatch.context() as patch:
        patch.setattr(Store, "get", dying_get)
        with pytest.raises(ConnectionResetError):
            fetch(url)
    parents = list((store_env / "stores").iterdir())
    assert len(parents) == 1 and list(parents[0].iterdir()) == []  # nothing left, nothing complete
    # What a SIGKILLed download leaves: a partial folder whose process (on this host) is gone.
    killed = parents[0] / f".partial-999999999-dead-{socket.gethostname()}"
    (killed / "videos").mkdir(parents=True)
    (killed / "videos" / "half.mp4").write_bytes(b"half")
    elsewhere = parents[0] / ".partial-999999999-busy-another-host"  # a cache on a shared disk: not ours to judge
    elsewhere.mkdir()
    copy = fetch(url)
    assert _bytes(copy) == _bytes(local_reference)
    assert sorted(p.name for p in parents[0].iterdir()) == sorted([copy.name, elsewhere.name])  # killed one gone


def test_finetune_reads_the_dataset_from_s3_and_writes_its_checkpoint_there(s3_server, store_env, local_reference,
                                                                            tmp_path):
    from narrated.reward.checkpoint import load_checkpoint

    data, out = _url(s3_server, "ft/nvd"), _url(s3_server, "ft/hardneg")
    publish(local_reference, data)
    common = ["--init", "None", "--epochs", "1", "--no-progress", "--runs", str(tmp_path / "runs")]
    main(["finetune", "--data", str(local_reference), "--out", str(tmp_path / "local"), *common])
    main(["finetune", "--data", data, "--out", out, *common])
    store = Store(out, parse_options(s3_server["options"]))
    local = _bytes(tmp_path / "local")
    assert set(store.files()) == set(local)
    for name in ("model.safetensors", "vocab.json", "trainer.safetensors"):
        assert store.fs.cat_file(store.path(name)) == local[name], name
    trainer = [json.loads(text) for text in (store.fs.cat_file(store.path("trainer.json")), local["trainer.json"])]
    for state in trainer:
        for epoch in state["history"]:
            epoch.pop("seconds")  # wall time
    assert trainer[0] == trainer[1]
    model, vocab, _ = load_checkpoint(out)  # the API reads a checkpoint URL too
    assert len(vocab) == model.config.vocab_size


def test_pretrain_to_s3_then_finetune_from_that_init(s3_server, store_env, local_reference, tmp_path, capsys):
    data, init = _url(s3_server, "chain/nvd"), _url(s3_server, "chain/pretrained")
    publish(local_reference, data)
    pretrain = ["pretrain", "--images", "16", "--epochs", "1", "--no-progress", "--runs", "None"]
    finetune = ["finetune", "--epochs", "1", "--no-progress", "--runs", "None"]
    main([*pretrain, "--out", str(tmp_path / "pre")])
    main([*finetune, "--init", str(tmp_path / "pre"), "--data", str(local_reference), "--out", str(tmp_path / "a")])
    capsys.readouterr()
    main([*pretrain, "--out", init])
    assert f"{init}: uploaded " in capsys.readouterr().out  # one line says where the checkpoint went
    main([*finetune, "--init", init, "--data", data, "--out", str(tmp_path / "b")])
    store = Store(init, parse_options(s3_server["options"]))
    pre = _bytes(tmp_path / "pre")
    assert set(store.files()) == set(pre) >= {"static.npz", "model.safetensors", "config.json"}
    assert store.fs.cat_file(store.path("model.safetensors")) == pre["model.safetensors"]
    a, b = _bytes(tmp_path / "a"), _bytes(tmp_path / "b")
    for name in ("model.safetensors", "vocab.json", "trainer.safetensors"):
        assert a[name] == b[name], name


def test_staged_uploads_only_a_finished_run_and_resumes_from_the_store(s3_server, store_env, monkeypatch):
    url = _url(s3_server, "staged/run")
    with pytest.raises(RuntimeError), staged(url) as out:
        (out / "config.json").write_text("{}")
        raise RuntimeError("killed mid-run")
    store = Store(url, parse_options(s3_server["options"]))
    assert store.files() == set()  # a failed run uploads nothing...
    with staged(url) as again:
        assert again == out and (again / "config.json").read_text() == "{}"  # ...and keeps its local progress
        (again / "weights.bin").write_bytes(b"w1")
    assert store.files() == {"config.json", "weights.bin"}
    store.fs.pipe_file(store.path("weights.bin"), b"w2")  # another machine continued the run
    with staged(url) as third:
        assert (third / "weights.bin").read_bytes() == b"w2"  # the store's newer files are what resumes
    # An upload killed half-way over an existing folder leaves it without its record (config.json): incomplete.
    real_put, calls = Store.put, {"n": 0}

    def dying_put(self, local, rel):
        calls["n"] += 1
        if calls["n"] == 2:
            raise ConnectionResetError("the network went away")
        real_put(self, local, rel)

    monkeypatch.setattr(Store, "put", dying_put)
    with pytest.raises(ConnectionResetError):
        publish(third, url)
    assert "config.json" not in store.files()


def test_train_policy_writes_its_run_to_s3(s3_server, store_env, tmp_path, monkeypatch):
    import narrated.policy.evaluate
    from narrated.policy.checkpoint import load_policy

    monkeypatch.setattr(narrated.policy.evaluate, "evaluate", lambda *a, **k: 0.0)  # the closing evaluation
    url = _url(s3_server, "policies")
    common = ["--timesteps", "40", "--learning-starts", "20", "--batch-size", "8", "--checkpoint-every", "20",
              "--no-progress", "--runs-dir", str(tmp_path / "runs"), "--name", "tiny"]
    main(["train-policy", "--output", str(tmp_path / "local"), *common])
    main(["train-policy", "--output", url, *common])
    store = Store(f"{url}/tiny", parse_options(s3_server["options"]))
    local = _bytes(tmp_path / "local" / "tiny")
    assert set(store.files()) == set(local) >= {"config.json", "model.safetensors", "resume/model.zip"}
    assert store.fs.cat_file(store.path("model.safetensors")) == local["model.safetensors"]
    assert load_policy(f"{url}/tiny").obs_mode == "object"


def test_instruct_runs_a_policy_from_s3(s3_server, store_env, capsys):
    from narrated.policy.instruct import DEFAULT_POLICY

    url = _url(s3_server, "policies/default")
    publish(DEFAULT_POLICY, url)
    sentence = "put the lego inside the blue bowl"
    main(["instruct", sentence, "--policy", str(DEFAULT_POLICY), "--no-detector"])
    local = capsys.readouterr().out
    main(["instruct", sentence, "--policy", url, "--no-detector"])
    remote = capsys.readouterr().out
    assert remote == local and "success" in remote.lower()


@pytest.mark.parametrize("command", [
    ["finetune", "--init", "None", "--data"],
    ["instruct", "put the lego in the bowl", "--policy"],
    ["plot", "--pretrained"],
])
def test_a_missing_url_is_one_line(s3_server, store_env, capsys, command):
    url = _url(s3_server, "no/such/folder")
    with pytest.raises(SystemExit) as exit_:
        main([*command, url])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and len(err.splitlines()) == 1, err
    assert err.startswith(f"narrated {command[0]}: error: ") and f"{url}: the store holds nothing there" in err


def test_an_unreachable_store_is_one_line(s3_server, store_env, monkeypatch, capsys):
    dead = {"client_kwargs": {"endpoint_url": f"http://127.0.0.1:{free_port()}"}, "key": "testing",
            "secret": "testing", "config_kwargs": {"retries": {"max_attempts": 1}, "connect_timeout": 2}}
    monkeypatch.setenv("NARRATED_STORAGE_OPTIONS", json.dumps(dead))
    with pytest.raises(SystemExit) as exit_:
        main(["finetune", "--init", "None", "--data", _url(s3_server, "nvd")])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and len(err.splitlines()) == 1, err
    assert "cannot list the store" in err and "endpoint_url" in err
    with pytest.raises(PathError, match="cannot list the store"):
        fetch(_url(s3_server, "nvd"))


def test_bad_options_in_the_environment_are_one_line_naming_the_variable(monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("NARRATED_STORAGE_OPTIONS", "{endpoint")
    monkeypatch.setenv("NARRATED_CACHE", str(tmp_path / "cache"))
    with pytest.raises(SystemExit) as exit_:
        main(["finetune", "--init", "None", "--data", "s3://bucket/nvd"])
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and err.startswith("narrated finetune: error: $NARRATED_STORAGE_OPTIONS is not JSON")
    assert not (tmp_path / "cache").exists()  # nothing written
