"""The shared progress display: plain lines when standard output is not a terminal, on a fake clock."""

from __future__ import annotations

import io

import pytest

from narrated import progressbar
from narrated.progressbar import PREFIX, PlainProgress, bar, duration, interactive


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def _plain(clock: FakeClock, **kwargs) -> tuple[PlainProgress, io.StringIO]:
    stream = io.StringIO()
    return PlainProgress(stream=stream, clock=clock, heartbeat=False, **kwargs), stream


def _lines(stream: io.StringIO) -> list[str]:
    return stream.getvalue().splitlines()


def test_a_line_at_start_every_interval_and_at_the_end():
    clock = FakeClock()
    progress, stream = _plain(clock, total=10, desc="videos", interval=30)
    assert _lines(stream) == [f"{PREFIX} videos: 0/10 (0%), started"]
    clock.now += 10
    progress.update(2)
    progress.tick()
    assert len(_lines(stream)) == 1  # under the interval: silent
    clock.now += 20
    progress.tick()  # 30 s after the start line, nothing advanced since: a line all the same
    # 2 done in 10 s: 8 more take 40 s from then, 20 s from now
    assert _lines(stream)[-1] == f"{PREFIX} videos: 2/10 (20%), 0m30s elapsed, about 0m20s left"
    clock.now += 29
    progress.update(3)
    assert len(_lines(stream)) == 2
    clock.now += 1
    progress.update(0)
    assert _lines(stream)[-1] == f"{PREFIX} videos: 5/10 (50%), 1m00s elapsed, about 0m58s left"  # 59 s for 5
    clock.now += 5
    progress.close()
    progress.close()  # once only
    assert _lines(stream)[-1] == f"{PREFIX} videos: 5/10 (50%), done in 1m05s"
    assert len(_lines(stream)) == 4


def test_no_gap_longer_than_the_interval_on_a_ticking_clock():
    clock = FakeClock()
    progress, stream = _plain(clock, total=3, desc="epochs", interval=30)
    printed = [clock.now]
    for _second in range(200):  # one slow step that never advances: the heartbeat's one-second ticks
        clock.now += 1
        before = len(_lines(stream))
        progress.tick()
        if len(_lines(stream)) > before:
            printed.append(clock.now)
    gaps = [b - a for a, b in zip(printed, printed[1:], strict=False)]
    assert gaps and max(gaps) <= 30
    assert "about ?" in _lines(stream)[-1]  # nothing done yet: no pace to estimate from


def test_iterating_counts_and_closes():
    clock = FakeClock()
    progress, stream = _plain(clock, iterable=range(4), desc="episodes", unit="episode")
    assert list(progress) == [0, 1, 2, 3]
    assert progress.closed
    assert _lines(stream)[-1].startswith(f"{PREFIX} episodes: 4/4 episode (100%), done in")


def test_an_exception_inside_says_stopped():
    clock = FakeClock()
    progress, stream = _plain(clock, total=2, desc="runs")
    with pytest.raises(RuntimeError), progress:
        raise RuntimeError("boom")
    assert _lines(stream)[-1] == f"{PREFIX} runs: 0/2 (0%), stopped after 0m00s"


def test_fraction_expected_time_and_note():
    clock = FakeClock()
    progress, stream = _plain(clock, total=1.0, desc="stage 1/7 data", unit="%", expected_s=150, note="first")
    assert _lines(stream) == [f"{PREFIX} stage 1/7 data: 0%, started, first"]
    clock.now += 30
    progress.set(0.0, note="")
    assert _lines(stream)[-1] == f"{PREFIX} stage 1/7 data: 0%, 0m30s elapsed, about 2m00s left"
    clock.now += 30
    progress.set(0.5)
    assert _lines(stream)[-1] == f"{PREFIX} stage 1/7 data: 50%, 1m00s elapsed, about 1m00s left"
    late, stream = _plain(clock, total=1.0, desc="rewards", unit="%", expected_s=60)
    clock.now += 90
    late.tick()  # past its estimate with nothing reported: no made-up "0m00s left"
    assert _lines(stream)[-1] == (f"{PREFIX} rewards: 0%, 1m30s elapsed, past its estimate of 1m00s, nothing "
                                  "reported yet")


def test_resumed_count_paces_on_this_run_only():
    clock = FakeClock()
    progress, stream = _plain(clock, total=10, initial=8, desc="epochs", interval=10)
    clock.now += 10
    progress.update(1)
    assert _lines(stream)[-1].endswith("0m10s elapsed, about 0m10s left")


def test_bar_is_plain_off_a_terminal_and_tqdm_on_one(monkeypatch):
    monkeypatch.setattr(progressbar, "interactive", lambda stream=None: False)
    with bar(total=2, desc="plain") as counted:
        assert isinstance(counted, PlainProgress)
        counted.update(2)
    monkeypatch.setattr(progressbar, "interactive", lambda stream=None: True)
    with bar(total=2, desc="tty") as drawn:
        assert not isinstance(drawn, PlainProgress)
    disabled = bar(range(3), disable=True)
    assert not isinstance(disabled, PlainProgress) and list(disabled) == [0, 1, 2]


def test_bar_prints_to_stdout_when_it_is_not_a_terminal(capsys):
    assert not interactive()  # pytest captures standard output
    for _ in bar(range(2), desc="captured"):
        pass
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{PREFIX} captured: 0/2 (0%), started"
    assert out[-1].startswith(f"{PREFIX} captured: 2/2 (100%), done in")


def test_duration():
    assert duration(65) == "1m05s"
    assert duration(0.4) == "0m00s"
    assert duration(None) == "?"
    assert duration(float("nan")) == "?"
