"""A two-node Ray cluster on this machine (loopback only) writing a dataset to the local S3 server."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from scaling_helpers import SMALL, dataset_files, free_port, two_node_cluster, wait_for_nodes, without_out

from narrated.storage import Store, parse_options

pytestmark = pytest.mark.slow


def test_two_node_cluster_generates_to_s3(s3_server, local_reference):
    pytest.importorskip("ray", reason="Ray is not installed (pip install -e '.[ray]')")
    url = f"s3://{s3_server['bucket']}/cluster"
    with two_node_cluster(free_port()) as address:
        assert wait_for_nodes(address, 2) == 2
        args = ["generate", "--executor", "ray", "--ray-address", address, "--workers", "2", "--out", url,
                "--storage-options", s3_server["options"], "--videos", "2", "--seed", "0",
                "--min-demos", str(SMALL["min_demos"]), "--max-demos", str(SMALL["max_demos"]),
                "--image-size", str(SMALL["image_size"])]
        done = subprocess.run([sys.executable, "-m", "narrated.cli", *args], capture_output=True, text=True,
                              timeout=600, env=os.environ.copy())
        assert done.returncode == 0, done.stderr[-2000:]
    store = Store(url, parse_options(s3_server["options"]))
    files = {rel: store.fs.cat_file(store.path(rel)) for rel in sorted(store.files())}
    files["meta/info.json"] = without_out(files["meta/info.json"])
    assert files == dataset_files(local_reference)
