"""Stores and clusters (issue 24 items 7 and 13): outputs on stores that keep nothing refused, a dead endpoint and a
store dying mid-run said in one line naming the URL (a rerun then completes), `--ray-address` checked, and
credentials masked in every error line, traceback, summary and saved record."""

from __future__ import annotations

import json
import logging
import socket

import pytest
from reliability_harness import assert_one_line_error

SECRET = "wJalrXUtnFEMI/K7MDENG+bPxRfiCYEXAMPLEKEY"
KEY = "AKIAIOSFODNN7EXAMPLE"
TINY = ("--videos", "2", "--min-demos", "1", "--max-demos", "1", "--image-size", "32")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _dead_options(**extra) -> str:
    """Storage options that reach nothing (a closed port), carrying credentials that must never be printed."""
    return json.dumps({"client_kwargs": {"endpoint_url": f"http://127.0.0.1:{_free_port()}"}, "key": KEY,
                       "secret": SECRET, "config_kwargs": {"retries": {"max_attempts": 1}, "connect_timeout": 1},
                       **extra})


def _no_secret(outcome) -> None:
    assert SECRET not in outcome.err + outcome.out and KEY not in outcome.err + outcome.out, outcome.err


# ------------------------------------------------------------------------------------ outputs that keep nothing

NOWHERE = ["memory://bucket/ds", "memory:///ds", "simplecache::memory://ds", "https://example.com/ds",
           "http://127.0.0.1:9/ds", "zip://ds::file.zip", "github://org:repo@main/ds"]
COMMANDS = {
    "generate": ("generate", "--out", "{url}", *TINY),
    "finetune": ("finetune", "--data", "{data}", "--init", "None", "--out", "{url}"),
    "pretrain": ("pretrain", "--out", "{url}", "--images", "10"),
    "train-policy": ("train-policy", "--output", "{url}", "--timesteps", "10"),
}


@pytest.mark.parametrize("url", NOWHERE)
@pytest.mark.parametrize("command", COMMANDS)
def test_an_output_on_a_store_that_keeps_nothing_is_refused(command, url, cli, clip):
    argv = [a.format(url=url, **clip) for a in COMMANDS[command]]
    outcome = cli(argv)
    assert_one_line_error(outcome, command, 2, "://")
    line = outcome.lines[0]
    assert "vanish when the command exits" in line or "is read-only" in line, line
    assert not outcome.changed


@pytest.mark.parametrize("argv", [
    ("export", "--data", "{data}", "--out", "memory://x/lr"),
    ("ingest", "{video}", "--transcript", "{vtt}", "--out", "s3://bucket/nvd"),
    ("export", "--data", f"s3://{KEY}:{SECRET.replace('/', '')}@bucket/nvd", "--out", "lr"),
    ("benchmark-rewards", "--out", "gs://bucket/results"),
    ("record", "--random", "--out", "file:///tmp/somewhere"),
], ids=["export-out", "ingest-out", "export-data", "rewards-out", "record-file-url"])
def test_a_url_given_to_a_local_path_option_is_refused_not_made_a_folder(argv, cli, clip):
    outcome = cli([a.format(**clip) for a in argv])
    assert_one_line_error(outcome, argv[0], 2, "is a URL, but this command takes a local path there")
    assert not outcome.changed  # was: a local folder named "memory:" or "s3:" holding the output
    _no_secret(outcome)
    assert SECRET.replace("/", "") not in outcome.err


@pytest.mark.parametrize("argv", [("generate", "--out", "s3://"), ("finetune", "--data", "{data}", "--init", "None",
                                                                   "--out", "gs:///"),
                                  ("train-policy", "--output", "s3://", "--timesteps", "10")])
def test_an_output_url_without_a_bucket_is_refused_before_work(argv, cli, clip):
    outcome = cli([a.format(**clip) for a in argv])
    assert_one_line_error(outcome, argv[0], 2, "names no bucket or folder after")
    assert not outcome.changed


def test_the_python_api_refuses_a_memory_output_too(tmp_path):
    from narrated.errors import PathError
    from narrated.staging import staged

    with pytest.raises(PathError, match="memory://"), staged("memory://x/ckpt"):
        pass


# ------------------------------------------------------------------------------------ dead and dying stores


@pytest.mark.parametrize("argv", [
    ("finetune", "--data", "s3://bucket/data", "--init", "None", "--out", "ft"),
    ("finetune", "--data", "{data}", "--init", "None", "--out", "s3://bucket/ckpt"),
    ("generate", "--out", "s3://bucket/ds", *TINY),
], ids=["read", "write-checkpoint", "generate"])
def test_a_dead_endpoint_is_one_line_naming_the_url_without_credentials(argv, cli, clip, monkeypatch):
    monkeypatch.setenv("NARRATED_STORAGE_OPTIONS", _dead_options())
    argv = [a.format(**clip) for a in argv]
    if argv[0] == "generate":
        argv += ["--storage-options", _dead_options()]
    url = next(a for a in argv if a.startswith("s3://"))
    outcome = cli(argv)
    assert_one_line_error(outcome, argv[0], 2, f"{url}: cannot list the store")
    assert "EndpointConnectionError" in outcome.err
    _no_secret(outcome)


def test_a_store_that_connects_on_open_is_one_line(cli):
    password = SECRET.replace("/", "").replace("+", "")
    outcome = cli(["generate", "--out", f"ftp://narrated:{password}@127.0.0.1:{_free_port()}/ds", *TINY])
    assert_one_line_error(outcome, "generate", 2, "ftp://***@127.0.0.1:")
    assert "cannot reach the store" in outcome.err and password not in outcome.err


def test_no_piece_of_a_password_with_a_slash_is_quoted(cli):
    outcome = cli(["generate", "--out", f"ftp://narrated:{SECRET}@127.0.0.1:{_free_port()}/ds", *TINY])
    assert outcome.code == 2 and len(outcome.lines) == 1, outcome.err
    assert not any(piece in outcome.err for piece in SECRET.split("/")), outcome.err


def test_options_the_store_does_not_take_are_one_line(cli, monkeypatch):
    outcome = cli(["generate", "--out", "s3://bucket/ds", *TINY, "--storage-options",
                   json.dumps({"no_such_option": 1, "secret": SECRET, "key": KEY})])
    assert outcome.code == 2 and len(outcome.lines) == 1, outcome.err
    assert "s3://bucket/ds" in outcome.err
    _no_secret(outcome)


@pytest.fixture
def s3(monkeypatch):
    """A moto S3 server on 127.0.0.1 that the test can stop and start again (same port, same contents)."""
    pytest.importorskip("s3fs")
    server_module = pytest.importorskip("moto.server")
    for name, value in {"AWS_ACCESS_KEY_ID": KEY, "AWS_SECRET_ACCESS_KEY": SECRET,
                        "AWS_DEFAULT_REGION": "us-east-1"}.items():
        monkeypatch.setenv(name, value)
    monkeypatch.delenv("AWS_PROFILE", raising=False)
    logging.getLogger("werkzeug").setLevel(logging.WARNING)
    port = _free_port()
    state = {"server": server_module.ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)}
    state["server"].start()
    options = json.dumps({"client_kwargs": {"endpoint_url": f"http://127.0.0.1:{port}"}, "key": KEY,
                          "secret": SECRET, "config_kwargs": {"retries": {"max_attempts": 1}, "connect_timeout": 1}})
    import s3fs

    s3fs.S3FileSystem(**json.loads(options)).mkdir("dying")

    def stop() -> None:
        state["server"].stop()

    def start() -> None:
        state["server"] = server_module.ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)
        state["server"].start()

    yield {"options": options, "stop": stop, "start": start}
    state["server"].stop()


def test_a_store_dying_mid_run_is_one_line_and_the_rerun_completes(s3, cli, tmp_path, monkeypatch):
    from narrated.storage import Store

    real_put, calls = Store.put, {"n": 0}

    def put_then_die(self, local, rel):
        calls["n"] += 1
        if calls["n"] == 3:  # the first video is half uploaded: the server goes away
            s3["stop"]()
        return real_put(self, local, rel)

    argv = ["generate", "--out", "s3://dying/ds", *TINY, "--storage-options", s3["options"]]
    with monkeypatch.context() as patch:
        patch.setattr(Store, "put", put_then_die)
        outcome = cli(argv)
    errors = [line for line in outcome.lines if "error" in line]  # tqdm's bar of the videos sits above it
    assert outcome.code == 1 and len(errors) == 1 and "Traceback" not in outcome.err, outcome.err
    assert errors[0].startswith("narrated generate: error: s3://dying/ds: the store failed while uploading videos/")
    assert "run the command again" in errors[0]
    _no_secret(outcome)
    s3["start"]()
    again = cli(argv)
    assert again.code == 0, again.err
    assert "s3://dying/ds: 2 videos" in " ".join(again.out.split())
    local = cli(["generate", "--out", "local", *TINY])
    assert local.code == 0, local.err
    from narrated.staging import fetch

    copy = fetch("s3://dying/ds", s3["options"])
    files = {str(p.relative_to(copy)): p.read_bytes() for p in copy.rglob("*") if p.is_file()}
    reference = {str(p.relative_to(tmp_path / "work" / "local")): p.read_bytes()
                 for p in (tmp_path / "work" / "local").rglob("*") if p.is_file()}
    assert set(files) == set(reference)
    assert all(files[k] == reference[k] for k in files if k != "meta/info.json")  # info.json records --out


# ------------------------------------------------------------------------------------ --ray-address

BAD_ADDRESSES = ["ray:/head", "http://head:8265", "head", "head:0", "head:70000", "ray://head", "tcp://1.2.3.4:1",
                 "head node:6379"]


@pytest.mark.parametrize("address", BAD_ADDRESSES)
@pytest.mark.parametrize("command", [("generate", "--out", "ds", *TINY), ("benchmark", "rewards", "--out", "b"),
                                     ("reproduce", "--quick", "--out", "r")], ids=["generate", "rewards", "reproduce"])
def test_a_malformed_ray_address_is_refused_before_work(command, address, cli):
    outcome = cli([*command, "--executor", "ray", "--ray-address", address])
    name = "benchmark-rewards" if command[0] == "benchmark" else command[0]
    assert_one_line_error(outcome, name, 2, "is not a Ray address")
    assert not outcome.changed


def test_a_ray_address_nothing_answers_is_one_line(cli):
    pytest.importorskip("ray")
    port = _free_port()
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        outcome = cli(["generate", "--out", "ds", *TINY, "--executor", "ray", "--ray-address", address])
        assert_one_line_error(outcome, "generate", 2, f"--ray-address {address}: no Ray cluster answered")


def test_a_malformed_ray_address_in_the_environment_is_named(monkeypatch):
    from narrated.errors import ConfigError
    from narrated.executors import make_executor

    monkeypatch.setenv("NARRATED_RAY_ADDRESS", "ray:/x")
    with pytest.raises(ConfigError, match=r"\$NARRATED_RAY_ADDRESS 'ray:/x' is not a Ray address"):
        make_executor("ray")


# ------------------------------------------------------------------------------------ secrets

MASKED = {
    "userinfo": (f"s3://{KEY}:{SECRET}@bucket/ds", "s3://***@bucket/ds"),
    "user-only": ("sftp://alice@host:22/data", "sftp://***@host:22/data"),
    "presigned": (f"https://b.s3.amazonaws.com/k?X-Amz-Credential={KEY}&X-Amz-Signature=abc123&x-id=GetObject",
                  "https://b.s3.amazonaws.com/k?X-Amz-Credential=***&X-Amz-Signature=***&x-id=GetObject"),
    "sas": ("az://c/d?sv=2022&sig=Zm9vYmFy&se=2030", "az://c/d?sv=2022&sig=***&se=2030"),
    "json-options": (json.dumps({"aws_access_key_id": KEY, "secret": SECRET, "token": "tok12345",
                                 "client_kwargs": {"endpoint_url": "http://h:9000", "region_name": "eu"}}),
                     json.dumps({"aws_access_key_id": "***", "secret": "***", "token": "***",
                                 "client_kwargs": {"endpoint_url": "http://h:9000", "region_name": "eu"}})),
    "a-cache-key-is-no-secret": ('{"key": "3f2a9c", "wall_s": 1.5}', '{"key": "3f2a9c", "wall_s": 1.5}'),
    "dict-repr": (repr({"aws_secret_access_key": SECRET, "video_key": "camera"}),
                  repr({"aws_secret_access_key": "***", "video_key": "camera"})),
    "no-secret": ("s3://bucket/ds/meta/info.json: not JSON", "s3://bucket/ds/meta/info.json: not JSON"),
    "email-is-not-a-url": ("write to alice@example.com", "write to alice@example.com"),
}


@pytest.mark.parametrize("case", MASKED)
def test_mask_secrets(case):
    from narrated.errors import mask_secrets

    text, expected = MASKED[case]
    assert mask_secrets(text) == expected


def test_secret_values_of_options_and_the_environment_are_masked_anywhere(monkeypatch):
    from narrated.errors import mask_secrets
    from narrated.storage import parse_options

    parse_options(json.dumps({"key": KEY, "client_kwargs": {"aws_session_token": "IQoJb3JpZ2luX2VjEXAMPLE"}}))
    assert mask_secrets(json.dumps({"key": KEY})) == '{"key": "***"}'  # s3fs's key id, once given as an option
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", "envsecret-1234")
    assert mask_secrets("botocore: signed with IQoJb3JpZ2luX2VjEXAMPLE and envsecret-1234") == \
        "botocore: signed with *** and ***"


def test_saved_records_are_masked(tmp_path):
    from narrated.atomic import write_json

    record = {"config": {"out": f"sftp://bob:{SECRET}@host/ds", "storage_options": {"password": "hunter2!",
                                                                                     "port": 22}},
              "video_key": "observation.images.camera", "n": 3}
    write_json(tmp_path / "r.json", record)
    saved = json.loads((tmp_path / "r.json").read_text())
    assert saved == {"config": {"out": "sftp://***@host/ds", "storage_options": {"password": "***", "port": 22}},
                     "video_key": "observation.images.camera", "n": 3}


def test_a_traceback_with_debug_is_masked(cli, monkeypatch):
    import narrated.demos.generate as generate

    def leaky(config, progress=True):
        raise RuntimeError(f"request to s3://{KEY}:{SECRET}@bucket failed")

    monkeypatch.setattr(generate, "generate_dataset", leaky)
    outcome = cli(["generate", "--out", "ds", "--videos", "1", "--debug"])
    assert outcome.code == 1 and "Traceback" in outcome.err
    assert "s3://***@bucket" in outcome.err
    _no_secret(outcome)


def test_a_summary_line_is_masked(cli, monkeypatch):
    import narrated.demos.generate as generate

    monkeypatch.setattr(generate, "generate_dataset", lambda config, progress=True: {
        "videos": 1, "demonstrations": 1, "frames": 1, "success_rate": 1.0, "failed": 0, "dropped": 0,
        "replanned": 0, "skipped": 0})
    outcome = cli(["generate", "--out", f"sftp://u:{SECRET}@127.0.0.1:1/ds", "--videos", "1"])
    if outcome.code == 0:  # the store is opened by generate_dataset, stubbed here: only the summary is printed
        assert "sftp://***@127.0.0.1:1/ds" in outcome.out
    _no_secret(outcome)


@pytest.mark.slow
def test_a_user_error_in_a_ray_task_is_raised_as_itself():
    ray = pytest.importorskip("ray")
    from narrated.errors import ConfigError
    from narrated.executors import RayExecutor
    from narrated.storage import parse_options  # importable on a Ray worker; raises a NarratedError for bad JSON

    with RayExecutor(None, workers=1) as executor, pytest.raises(ConfigError) as caught:
        list(executor.map(parse_options, ["{}", "{not json"]))
    assert type(caught.value) is ConfigError and "\n" not in str(caught.value)  # not Ray's wrapper, its traceback
    assert str(caught.value).startswith("--storage-options is not JSON")
    assert not ray.is_initialized()
