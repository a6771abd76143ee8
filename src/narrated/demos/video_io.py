"""Encoding and decoding the mp4s of a dataset: written atomically and decoded back before they take their
name (`write_video`, `verify_video`), read frame by frame (`read_video_frames`)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

from narrated.atomic import atomic_path
from narrated.demos.format import DatasetError
from narrated.errors import NarratedError


def write_video(path: str | os.PathLike, frames, fps: float, audio_path: str | os.PathLike | None = None) -> None:
    """Encode RGB frames (an iterable of (H, W, 3) uint8 arrays) as an mp4, atomically.

    With `audio_path` (a wav file) the audio is muxed in as AAC.
    """
    import imageio_ffmpeg

    with atomic_path(path) as tmp:
        writer, sent, size = None, 0, None
        for frame in frames:
            if writer is None:
                height, width = frame.shape[:2]
                size = (width, height)
                writer = imageio_ffmpeg.write_frames(
                    str(tmp),
                    (width, height),
                    fps=fps,
                    codec="libx264",
                    quality=None,
                    bitrate=None,
                    pix_fmt_out="yuv420p",
                    macro_block_size=1,
                    ffmpeg_log_level="error",
                    audio_path=None if audio_path is None else str(audio_path),
                    audio_codec=None if audio_path is None else "aac",
                    output_params=["-crf", "18", "-preset", "veryfast"],
                )
                writer.send(None)
            try:
                writer.send(frame.tobytes() if hasattr(frame, "tobytes") else bytes(frame))
            except (OSError, RuntimeError) as error:
                _encoder_failed(path, tmp, error)
            sent += 1
        if writer is None:
            raise ValueError(f"no frames to write to {path}")
        try:
            writer.close()
        except (OSError, RuntimeError) as error:
            _encoder_failed(path, tmp, error)
        _check_size_limit(path, tmp)
        try:
            verify_video(tmp, sent, size, name=path)
        except VideoError as error:
            # imageio-ffmpeg ignores ffmpeg's exit status: a write that failed for want of space (ffmpeg could not
            # write the mp4's index, the "moov atom") shows up only here, as an mp4 that does not decode.
            _check_disk_full(path, tmp, error)
            raise


def _check_size_limit(path: str | os.PathLike, tmp: Path) -> None:
    """Raise EFBIG if ffmpeg's output reached the process's file size limit (``ulimit -f``: ffmpeg is killed
    there, and what it leaves would only be reported as undecodable)."""
    import errno
    import resource

    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY and tmp.exists() and tmp.stat().st_size >= limit:
        raise OSError(errno.EFBIG, os.strerror(errno.EFBIG), str(path))


#: Free bytes below which a failed encode is put down to a full disk (ffmpeg's partial output still holds its space).
FULL_DISK_BYTES = 16 * 2**20


def _check_disk_full(path: str | os.PathLike, tmp: Path, error: BaseException) -> None:
    """Raise ENOSPC (the CLI's disk-full line, exit 1) if the disk of `tmp` is all but full, or EFBIG if ffmpeg's
    output reached ``ulimit -f``: the causes of a failed encode that `error` itself does not name."""
    import errno
    import shutil

    if shutil.disk_usage(tmp.parent).free < FULL_DISK_BYTES:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path)) from error
    _check_size_limit(path, tmp)


def _encoder_failed(path: str | os.PathLike, tmp: Path, error: BaseException) -> None:
    """Raise the real cause of an ffmpeg failure: a full disk as ENOSPC, anything else as `VideoError`."""
    _check_disk_full(path, tmp, error)
    detail = str(error).strip().splitlines()[-1] if str(error).strip() else type(error).__name__
    raise VideoError(f"{path}: ffmpeg could not encode the video ({detail}); check that the folder is writable "
                     "and the frames are (H, W, 3) uint8 with even H and W") from error


class VideoError(NarratedError):
    """A video could not be written, or what was written is not the video that was meant."""


def verify_video(path: str | os.PathLike, n_frames: int, size: tuple[int, int] | None,
                 name: str | os.PathLike | None = None) -> None:
    """Decode the mp4 at `path`; raise `VideoError` unless it has `n_frames` frames of (width, height) `size`."""
    import imageio_ffmpeg

    try:
        reader = imageio_ffmpeg.read_frames(str(path))
        meta = next(reader)
        reader.close()
        count, _ = imageio_ffmpeg.count_frames_and_secs(str(path))
    except (RuntimeError, StopIteration, OSError) as error:
        raise VideoError(f"{name or path}: the encoded video cannot be decoded ({_last_line(error)}); nothing was "
                         "kept (frames must be (H, W, 3) uint8 with even H and W)") from error
    if count != n_frames or (size is not None and tuple(meta["size"]) != tuple(size)):
        raise VideoError(f"{name or path}: the encoded video has {count} frames of {meta['size']}, not {n_frames} "
                         f"of {size}; nothing was kept (check free disk space and run again)")


def read_video_frames(path: str | os.PathLike, fps: float | None = None) -> Iterator:
    """Decode an mp4 into (H, W, 3) uint8 arrays, one by one; with `fps`, refuse a video of another rate."""
    import imageio_ffmpeg
    import numpy as np

    reader = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    try:
        meta = next(reader)
    except (RuntimeError, StopIteration, OSError) as error:
        raise DatasetError(f"{path}: the video cannot be decoded ({_last_line(error)}); regenerate or re-ingest it"
                           ) from error
    width, height = meta["size"]
    if fps is not None and meta.get("fps") and abs(float(meta["fps"]) - fps) > 0.01 * fps:
        reader.close()
        raise DatasetError(f"{path} plays at {meta['fps']:g} fps but the dataset says {fps:g} fps; "
                           "regenerate or re-ingest it")
    try:
        for raw in reader:
            yield np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3)
    except RuntimeError as error:
        raise DatasetError(f"{path}: the video is corrupt ({_last_line(error)}); regenerate or re-ingest it") from error
    finally:
        reader.close()


def _last_line(error: BaseException) -> str:
    """The last non-empty line of an error's message (ffmpeg's own output comes before its verdict)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__
