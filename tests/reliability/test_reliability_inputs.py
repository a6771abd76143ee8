"""Transcripts in other encodings, pipes and absurd shapes; output clip at their limits (long names, ``--out .``,
symbolic links, the umask, console markup). Issue 24 items 5 and 6."""

from __future__ import annotations

import json
import os
import stat
import threading
import time
from pathlib import Path

import pytest
from reliability_harness import assert_nothing_half_written, assert_one_line_error

SRT = "1\n00:00:00,000 --> 00:00:01,000\nput the duck in the red box\n\n2\n00:00:01,200 --> 00:00:01,900\nnow the cup\n"
VTT = "WEBVTT\n\n00:00:00.000 --> 00:00:01.000\nput the duck in the red box\n"
WORDS = {"segments": [{"start": 0.0, "end": 1.0, "text": "put the duck on the book.",
                       "words": [{"word": w, "start": 0.1 * i, "end": 0.1 * i + 0.08}
                                 for i, w in enumerate(["put", "the", "duck", "on", "the", "book."])]}]}

# ----------------------------------------------------------------------------------------------- transcripts

ENCODINGS = ["utf-16-le", "utf-16-be", "utf-32-le", "utf-32-be", "utf-16", "utf-32", "utf-8-sig"]


@pytest.mark.parametrize("suffix,text", [(".srt", SRT), (".vtt", VTT), (".json", json.dumps(WORDS))],
                         ids=["srt", "vtt", "json"])
@pytest.mark.parametrize("encoding", ENCODINGS)
def test_transcripts_in_utf16_and_utf32_read_as_their_utf8_copy(tmp_path, suffix, text, encoding):
    from narrated.demos.transcripts import read_transcript

    plain, wide = tmp_path / f"plain{suffix}", tmp_path / f"wide{suffix}"
    plain.write_text(text, encoding="utf-8")
    wide.write_bytes(text.encode(encoding))  # the BOM-less codecs write none: sniffed from the zero bytes
    assert read_transcript(wide) == read_transcript(plain)


def test_non_ascii_utf16_without_bom_still_reads(tmp_path):
    from narrated.demos.transcripts import read_transcript

    text = SRT.replace("red box", "rote Schachtel (grün, ä)")
    path = tmp_path / "de.srt"
    path.write_bytes(text.encode("utf-16-le"))
    assert read_transcript(path)[0].text == "put the duck in the rote Schachtel (grün, ä)"


BAD_TRANSCRIPTS = {
    # name: (file name, bytes, message fragment)
    "binary-nul": ("x.srt", b"1\n00:00\x00\x00\x17\xff:01,000\n", "not UTF-8 text"),
    "nul-in-utf8": ("x.vtt", b"WEBVTT\n\n\x00\x00\x00x\n", "NUL bytes"),
    "latin1": ("x.srt", "1\n00:00:00,000 --> 00:00:01,000\nput the duck in the b\u00f6x\n".encode("latin-1"),
               "not UTF-8 text"),
    "deep-json": ("x.json", b"[" * 50_000 + b"]" * 50_000, "nested 50000 levels deep"),
    "deep-json-objects": ("x.json", b'{"a":' * 40 + b"1" + b"}" * 40, "nested 40 levels deep"),
    "brackets-in-strings-are-not-depth": ("x.json", json.dumps({"segments": [{"start": 0, "end": 1,
                                          "text": "[[[[" * 20}]}).encode(), "segment 1"),
    "utf16-garbage": ("x.srt", (SRT + "\ud800").encode("utf-16-le", "surrogatepass"), "not UTF-16-LE text"),
}


@pytest.mark.parametrize("case", BAD_TRANSCRIPTS)
def test_damaged_transcripts_are_one_line(case, tmp_path):
    from narrated.demos.transcripts import TranscriptError, read_transcript

    name, data, message = BAD_TRANSCRIPTS[case]
    path = tmp_path / name
    path.write_bytes(data)
    if case == "brackets-in-strings-are-not-depth":  # reads (no depth refusal); its 20 s text outlasts a 0.5 s video
        with pytest.raises(TranscriptError, match="ends at"):
            read_transcript(path, duration=0.5)
        return
    with pytest.raises(TranscriptError, match=message.replace("(", r"\(")):
        read_transcript(path)


def test_an_oversized_transcript_is_refused_before_it_is_read(tmp_path, monkeypatch):
    import narrated.demos.transcripts as transcripts

    monkeypatch.setattr(transcripts, "MAX_TRANSCRIPT_BYTES", 1000)
    path = tmp_path / "big.srt"
    path.write_text(SRT * 100)
    with pytest.raises(transcripts.TranscriptError, match="longer than"):
        transcripts.read_transcript(path)


def _writer(path: Path, data: bytes, delay: float = 0.3) -> threading.Thread:
    def write() -> None:
        time.sleep(delay)
        with open(path, "wb") as handle:
            handle.write(data)

    thread = threading.Thread(target=write, daemon=True)
    thread.start()
    return thread


@pytest.mark.parametrize("name,text", [("talk.vtt", VTT), ("talk", SRT), ("talk", VTT), ("talk", json.dumps(WORDS))],
                         ids=["named-vtt", "sniffed-srt", "sniffed-vtt", "sniffed-json"])
def test_a_named_pipe_is_read_as_a_stream(tmp_path, name, text):
    from narrated.demos.transcripts import read_transcript

    plain = tmp_path / f"plain{'.json' if text.startswith('{') else '.vtt' if 'WEBVTT' in text else '.srt'}"
    plain.write_text(text)
    pipe = tmp_path / name
    os.mkfifo(pipe)
    thread = _writer(pipe, text.encode("utf-16"))
    assert read_transcript(pipe) == read_transcript(plain)
    thread.join()


def test_a_pipe_nobody_writes_is_refused_after_the_wait(tmp_path, monkeypatch):
    import narrated.demos.transcripts as transcripts

    monkeypatch.setattr(transcripts, "PIPE_WAIT_S", 0.2)
    pipe = tmp_path / "talk.vtt"
    os.mkfifo(pipe)
    with pytest.raises(transcripts.TranscriptError, match="nothing wrote to"):
        transcripts.read_transcript(pipe)


def test_an_empty_stream_is_named_empty():
    from narrated.demos.transcripts import TranscriptError, read_transcript

    with pytest.raises(TranscriptError, match="/dev/null: the transcript is empty"):
        read_transcript("/dev/null")


def test_a_pipe_of_no_known_format_is_one_line(tmp_path):
    from narrated.demos.transcripts import TranscriptError, read_transcript

    pipe = tmp_path / "talk"
    os.mkfifo(pipe)
    thread = _writer(pipe, b"hello there\n", delay=0.1)
    with pytest.raises(TranscriptError, match="cannot tell the transcript's format"):
        read_transcript(pipe)
    thread.join()


def test_ingest_reads_a_utf16_transcript_from_a_pipe(cli, clip, tmp_path):
    pipe = tmp_path / "work" / "talk.vtt.pipe"
    os.mkfifo(pipe)
    thread = _writer(pipe, VTT.encode("utf-16-le"), delay=0.5)
    outcome = cli(["ingest", clip["video"], "--transcript", str(pipe), "--out", "ing"])
    thread.join()
    assert outcome.code == 0, outcome.err
    narration = next((tmp_path / "work" / "ing" / "narration").glob("*.vtt"))
    assert "put the duck in the red box" in narration.read_text()


def test_ingest_refuses_a_socket_as_transcript(cli, clip, tmp_path):
    import socket

    where = tmp_path / "work" / "s.vtt"
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(where))
        outcome = cli(["ingest", clip["video"], "--transcript", str(where), "--out", "ing"])
    assert_one_line_error(outcome, "ingest", 2, "is not a file (a socket")


@pytest.mark.parametrize("case", ["deep-json", "binary-nul"])
def test_ingest_of_a_damaged_transcript_is_one_line_and_writes_nothing(case, cli, clip, tmp_path):
    name, data, message = BAD_TRANSCRIPTS[case]
    path = tmp_path / "work" / name
    path.write_bytes(data)
    outcome = cli(["ingest", clip["video"], "--transcript", str(path), "--out", "ing"])
    assert_one_line_error(outcome, "ingest", 2, message)
    assert not (tmp_path / "work" / "ing").exists()


# ----------------------------------------------------------------------------------------------- clip


def _ingest(cli, clip, out: str, *extra: str):
    return cli(["ingest", clip["video"], "--transcript", clip["vtt"], "--out", out, *extra])


@pytest.mark.parametrize("length", [200, 240, 255])
def test_a_long_legal_out_name_gets_a_staging_folder_that_fits(length, cli, clip, tmp_path):
    name = ("n" * length)[:length]
    outcome = _ingest(cli, clip, name)
    assert outcome.code == 0, outcome.err
    assert (tmp_path / "work" / name / "meta" / "info.json").is_file()
    assert _ingest(cli, clip, name, "--overwrite").code == 0  # the ".replaced" name fits as well
    assert sorted(p.name for p in (tmp_path / "work").iterdir()) == sorted([name, "talk.vtt"])


def test_a_long_non_ascii_name_is_cut_on_a_character(cli, clip, tmp_path):
    from narrated.folders import NAME_MAX, hidden_name

    name = "ä" * 127  # 254 bytes
    prefix = hidden_name(name, "ingest", 8)
    assert len(prefix.encode()) + 8 <= NAME_MAX
    prefix.encode().decode()  # whole characters
    assert _ingest(cli, clip, name).code == 0
    assert (tmp_path / "work" / name / "meta" / "info.json").is_file()


def test_out_dot_in_an_empty_folder_works_and_keeps_the_folder(cli, clip, tmp_path, monkeypatch):
    here = tmp_path / "empty"
    here.mkdir()
    inode = here.stat().st_ino
    monkeypatch.chdir(here)
    outcome = _ingest(cli, clip, ".")
    assert outcome.code == 0, outcome.err
    assert here.stat().st_ino == inode  # the user's shell is still in it
    assert (here / "meta" / "info.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    again = _ingest(cli, clip, ".", "--overwrite")
    assert again.code == 0, again.err
    assert here.stat().st_ino == inode and (Path.cwd() / "meta" / "info.json").is_file()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_out_dot_in_a_folder_that_holds_files_is_refused(cli, clip, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path / "work")
    outcome = _ingest(cli, clip, ".")
    assert_one_line_error(outcome, "ingest", 2, "already holds files")


def test_overwrite_of_a_symlinked_out_replaces_its_target_and_keeps_the_link(cli, clip, tmp_path):
    work = tmp_path / "work"
    assert _ingest(cli, clip, "real").code == 0
    (work / "link").symlink_to(work / "real")
    outcome = _ingest(cli, clip, "link", "--overwrite", "--video-id", "again")
    assert outcome.code == 0, outcome.err
    assert (work / "link").is_symlink() and (work / "real" / "videos" / "again.mp4").is_file()
    assert not (work / "real" / "videos" / f"{clip['vid']}.mp4").exists()
    assert [p.name for p in work.iterdir() if p.name.startswith(".")] == []


def test_a_symlinked_out_to_an_empty_folder_elsewhere(cli, clip, tmp_path):
    elsewhere = tmp_path / "disk" / "target"
    elsewhere.mkdir(parents=True)
    (tmp_path / "work" / "link").symlink_to(elsewhere)
    outcome = _ingest(cli, clip, "link")
    assert outcome.code == 0, outcome.err
    assert (elsewhere / "meta" / "info.json").is_file() and (tmp_path / "work" / "link").is_symlink()


@pytest.mark.parametrize("mask", [0o022, 0o002, 0o077])
def test_output_folders_and_files_follow_the_umask(mask, cli, clip, tmp_path):
    old = os.umask(mask)
    try:
        outcome = _ingest(cli, clip, "ing")
    finally:
        os.umask(old)
    assert outcome.code == 0, outcome.err
    root = tmp_path / "work" / "ing"
    for path in [root, *root.rglob("*")]:
        expected = (0o777 if path.is_dir() else 0o666) & ~mask
        if path.suffix == ".mp4":  # copied from the source video: its own mode is kept by copyfile's open()
            continue
        assert stat.S_IMODE(path.stat().st_mode) == expected, (path, oct(path.stat().st_mode))


def test_console_markup_in_a_path_is_printed_as_it_is(cli, tmp_path):
    outcome = cli(["generate", "--out", "[red]nvd", "--videos", "1", "--min-demos", "1", "--max-demos", "1",
                   "--image-size", "32"])
    assert outcome.code == 0, outcome.err
    assert "[red]nvd:" in outcome.out
    assert (tmp_path / "work" / "[red]nvd" / "meta" / "info.json").is_file()
    assert_nothing_half_written(tmp_path)


@pytest.mark.parametrize("argv", [("generate", "--out", "ds", "--videos", "1"),
                                  ("export", "--data", "x", "--out", "y")])
def test_a_deleted_working_folder_is_named_as_such(argv, cli, tmp_path, monkeypatch):
    gone = tmp_path / "gone"
    gone.mkdir()
    monkeypatch.chdir(gone)
    gone.rmdir()
    outcome = cli(list(argv))
    assert_one_line_error(outcome, argv[0], 2, "the working folder no longer exists")


@pytest.mark.parametrize("argv", [("ingest", "{video}", "--transcript", "{vtt}", "--out", "d\udcff"),
                                  ("generate", "--out", "ds\udce9t\udce9", "--videos", "1"),
                                  ("export", "--data", "in\udcff", "--out", "lr")])
def test_a_path_that_is_not_utf8_is_one_line(argv, cli, clip):
    outcome = cli([a.format(**clip) for a in argv])  # bytes 0xff / 0xe9 reach Python as surrogates
    assert_one_line_error(outcome, argv[0], 2, "is not UTF-8 (byte 0x")
    assert not outcome.changed


@pytest.mark.parametrize("text,message", [
    ('{"segments": [{"start": 0, "end": 1' + "0" * 400 + ', "text": "hi"}]}', "has end a huge number"),
    ('{"words": 5}', "'words' is a list of word objects"),
    ('{"segments": [{"start": 0, "end": 1, "text": "hi", "words": 7}]}', "'words' is a list of word objects"),
    ('{"segments": [5, {"words": [{"word": "a", "start": 0, "end": 1}]}]}', "segment 1 is not an object"),
], ids=["400-digit-time", "words-a-number", "segment-words-a-number", "segment-a-number"])
def test_json_transcripts_of_the_wrong_shape_are_one_line(text, message, tmp_path):
    from narrated.demos.transcripts import TranscriptError, read_transcript

    path = tmp_path / "odd.json"
    path.write_text(text)
    with pytest.raises(TranscriptError, match=message):
        read_transcript(path)
