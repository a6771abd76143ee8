"""Fixtures of the scale-out tests: a local Ray (2 CPUs, no dashboard) and an S3 server on 127.0.0.1 (moto)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
from scaling_helpers import SMALL, free_port

BUCKET = "narrated-test"


@pytest.fixture(scope="session")
def local_reference(tmp_path_factory) -> Path:
    """A 2-video dataset (seeds 0, 1; `SMALL`) made by the local executor with one worker."""
    from narrated.demos.generate import Config, generate_dataset

    out = tmp_path_factory.mktemp("local")
    generate_dataset(Config(out=str(out), videos=2, seed=0, **SMALL), progress=False)
    return out


@pytest.fixture(scope="session")
def local_ray():
    """A local Ray with 2 CPUs for the tests of this folder, shut down after them."""
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install -e '.[ray]')")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, _node_ip_address="127.0.0.1")
    yield ray
    ray.shutdown()


@pytest.fixture(scope="session")
def s3_server(tmp_path_factory):
    """moto's S3 server on 127.0.0.1 with one bucket; yields the --storage-options JSON that reaches it."""
    pytest.importorskip("s3fs", reason="s3fs is not installed (pip install -e '.[ray]')")
    server_module = pytest.importorskip("moto.server", reason="moto[server] is not installed (pip install -e '.[ray]')")
    mp = pytest.MonkeyPatch()
    for name, value in {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing",
                        "AWS_DEFAULT_REGION": "us-east-1"}.items():
        mp.setenv(name, value)
    mp.delenv("AWS_PROFILE", raising=False)
    logging.getLogger("werkzeug").setLevel(logging.WARNING)  # no line per request in the test log
    port = free_port()
    server = server_module.ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)
    server.start()
    endpoint = f"http://127.0.0.1:{port}"
    options = json.dumps({"client_kwargs": {"endpoint_url": endpoint}, "key": "testing", "secret": "testing"})
    import s3fs

    s3fs.S3FileSystem(**json.loads(options)).mkdir(BUCKET)
    yield {"endpoint": endpoint, "options": options, "bucket": BUCKET}
    server.stop()
    mp.undo()
