"""`--out s3://...`: a dataset written to an S3 server (moto, on 127.0.0.1) is the local one, byte for byte."""

from __future__ import annotations

import pytest
from scaling_helpers import SMALL, dataset_files, without_out

from narrated.cli import main
from narrated.demos.generate import Config, generate_dataset, video_id
from narrated.errors import PathError
from narrated.storage import Store, is_remote, local_folder, parse_options


def store_files(store: Store) -> dict[str, bytes]:
    files = {rel: store.fs.cat_file(store.path(rel)) for rel in sorted(store.files())}
    files["meta/info.json"] = without_out(files["meta/info.json"])
    return files


def test_locations_are_told_apart(tmp_path):
    assert is_remote("s3://bucket/nvd") and is_remote("gs://b/x")
    assert not is_remote(tmp_path) and not is_remote(f"file://{tmp_path}")
    assert local_folder(f"file://{tmp_path}") == tmp_path
    with pytest.raises(Exception, match="--storage-options is not JSON"):
        parse_options("{endpoint")


def test_generate_to_s3_is_byte_identical_and_resumes(s3_server, local_reference):
    url = f"s3://{s3_server['bucket']}/nvd"
    main(["generate", "--out", url, "--storage-options", s3_server["options"], "--videos", "2", "--seed", "0",
          "--min-demos", "2", "--max-demos", "2", "--image-size", "48"])  # the command line, as a user types it
    store = Store(url, parse_options(s3_server["options"]))
    assert store_files(store) == dataset_files(local_reference)
    # A killed upload's temporary key and a video whose record never landed: the re-run cleans and redoes.
    store.fs.pipe_file(store.path(f"videos/.{video_id(1)}.mp4.tmp-dead"), b"partial")
    store.fs.rm(store.path(f"meta/episodes/{video_id(1)}.json"))
    config = Config(out=url, storage_options=s3_server["options"], videos=2, seed=0, **SMALL)
    assert generate_dataset(config, progress=False)["skipped"] == 1
    assert store_files(store) == dataset_files(local_reference)
    with pytest.raises(PathError, match=f"--out {url} holds a dataset made with other settings"):
        generate_dataset(Config(out=url, storage_options=s3_server["options"], videos=2, seed=3, **SMALL),
                         progress=False)


def test_failed_upload_leaves_no_key(s3_server, tmp_path):
    store = Store(f"s3://{s3_server['bucket']}/atomic", parse_options(s3_server["options"]))
    with pytest.raises(FileNotFoundError):
        store.put(tmp_path / "missing.bin", "a/b.bin")
    assert store.files() == set()
