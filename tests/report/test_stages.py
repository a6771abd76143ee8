import pytest

from narrated.report.stages import Stage, run_pipeline


def _pipeline(calls, fail_in=None, size=3):
    def make(name):
        def run(ctx):
            calls.append(name)
            (ctx.folder / "out.txt").write_text(name)
            if name == fail_in:
                raise KeyboardInterrupt
            ctx.advance(0.5)
            return {"name": name, "inputs": sorted(ctx.inputs)}

        return run

    return [
        Stage("a", make("a"), {"size": size}),
        Stage("b", make("b"), {}, depends=("a",)),
        Stage("c", make("c"), {"x": 1}, depends=("b",)),
    ]


def test_second_run_skips_finished_stages(tmp_path):
    calls = []
    first = run_pipeline(_pipeline(calls), tmp_path)
    assert calls == ["a", "b", "c"] and not any(r.cached for r in first.values())
    assert first["c"].results["inputs"] == ["b"]
    second = run_pipeline(_pipeline(calls), tmp_path)
    assert calls == ["a", "b", "c"] and all(r.cached for r in second.values())


def test_changed_parameters_rerun_the_stage_and_those_after(tmp_path):
    calls = []
    run_pipeline(_pipeline(calls), tmp_path)
    run_pipeline(_pipeline(calls, size=4), tmp_path)
    assert calls == ["a", "b", "c", "a", "b", "c"]


def test_interrupted_stage_restarts_cleanly(tmp_path):
    calls = []
    with pytest.raises(KeyboardInterrupt):
        run_pipeline(_pipeline(calls, fail_in="b"), tmp_path)
    (tmp_path / "b" / "stale.txt").write_text("left over")
    run_pipeline(_pipeline(calls), tmp_path)
    assert calls == ["a", "b", "b", "c"]
    assert not (tmp_path / "b" / "stale.txt").exists()


def test_force_redoes_one_stage(tmp_path):
    calls = []
    run_pipeline(_pipeline(calls), tmp_path)
    run_pipeline(_pipeline(calls), tmp_path, force=("b",))
    assert calls == ["a", "b", "c", "b"]
    with pytest.raises(ValueError, match="unknown stage"):
        run_pipeline(_pipeline(calls), tmp_path, force=("nope",))


def test_progress_reports_time_left(tmp_path):
    seen = []
    run_pipeline(_pipeline([]), tmp_path, on_progress=lambda name, fraction, left: seen.append((name, fraction, left)))
    assert seen[-1][0] == "c" and seen[-1][1] == 1.0 and seen[-1][2] == 0.0
    assert {name for name, _, _ in seen} == {"a", "b", "c"}
