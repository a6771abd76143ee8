"""Speech recognition accuracy on narrations spoken by espeak-ng: word error rate and boundary error.

Narration scripts come from the simulator's narrator (`narrated.sim.narration.narrate`, the generator's
templates and catalogue), one utterance per demonstration, each demonstration lasting a random 3.5-6.5 s
(the true cue runs from one utterance's start to the next's, as in the generator's WebVTT). Each script is
spoken into one wav with the generator's own `speak_cues` (espeak-ng, the voices ``narrated generate
--audio`` uses), then recognised with `narrated.demos.asr` and cut into utterances exactly as ``narrated
ingest --asr`` does (sentence ends and pauses, then each utterance stretched to the next one's start).

Measured:

* WER: word-level edit distance between the recognised and the true narration, over `tokenize` words
  (lowercase, punctuation dropped, no other normalisation), summed over scripts, divided by the number
  of true words.
* Boundary error: for each true cue start (a demonstration boundary), the distance to the nearest
  recognised utterance start; the median over all cues. Also how many scripts got exactly as many
  utterances as cues.
* Goal accuracy through ASR: the rule parser's goal of each recognised utterance (matched to the true
  cue by time) equal to the goal of the true utterance: exactly (subject and object phrases as said),
  and as catalogue objects (the assets the phrases name, and the relation: what training needs).
* With ``--drop``, utterances whose goal is uncertain (`narrated.demos.asr_goals.judge`: unparseable,
  naming no known object, or a word heard with probability below ``--min-probability``) are dropped:
  the fraction dropped, and the goal accuracy over the utterances kept: precision (right goals of those
  kept) and recall (right goals kept, of all utterances with a goal). Unless ``--no-recover``, an uncertain
  utterance is first read again (`narrated.demos.asr_goals.recover`: its audio alone, the object names and
  relation phrases in the prompt, the beam's 5 best readings) and dropped only if no reading is sure; an
  utterance in which two narrations ran together is first cut in two (`split_narrations`).

``--hints`` biases the decoder with the object names and relation phrases (prompt and hot words,
`narrated.demos.asr_goals.decoder_hints`); ``--correct`` repairs the recognised text against the lexicon
(`narrated.demos.asr_goals.correct_text`). Tune on other seeds than the reported ones (``--seed``).

Usage::

    python benchmarks/asr_accuracy.py [--scripts 6] [--utterances 10] [--model bundled]
        [--prompt none|default|catalogue] [--no-vad] [--hints] [--correct]
        [--drop [--min-probability P] [--no-recover]] [--seed S]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from narrated.demos.asr import BUNDLED, DEFAULT_PROMPT, transcribe_heard
from narrated.demos.asr_goals import DEFAULT_MIN_PROBABILITY
from narrated.demos.format import Cue
from narrated.demos.transcripts import DEFAULT_PAUSE, extend_cues
from narrated.language import ParseError, parse_goal, tokenize


def narration_script(rng: np.random.Generator, utterances: int) -> tuple[list[Cue], float]:
    """Cues of one narrated video (utterances from the simulator's narrator) and its duration."""
    from narrated.sim.assets import catalogue
    from narrated.sim.narration import narrate
    from narrated.sim.teacher import TeacherConfig

    objects, containers = catalogue(kind="object", split="seen"), catalogue(kind="container", split="seen")
    colors = ("red", "green", "blue", "yellow", "orange", "purple", "white", "black")
    relations = ("in", "on", "behind", "in front of", "left of", "right of")
    cues, start = [], float(rng.uniform(0.3, 1.0))
    for _ in range(utterances):
        relation = relations[int(rng.integers(len(relations)))]
        subject = objects[int(rng.integers(len(objects)))]
        pool = [c for c in containers] if relation == "in" else [o for o in objects + containers if o != subject]
        if relation == "on":
            pool = [o for o in pool if o.flat_top] or pool
        reference = pool[int(rng.integers(len(pool)))]
        color = lambda: colors[int(rng.integers(len(colors)))]  # noqa: E731
        text = narrate(relation, (subject, color()), (reference, color()), rng, TeacherConfig().say_color)
        length = float(rng.uniform(3.5, 6.5))
        cues.append(Cue(start, start + length, text))
        start += length
    return cues, start + 0.5


def word_errors(reference: list[str], hypothesis: list[str]) -> int:
    """Word-level Levenshtein distance (substitutions + deletions + insertions)."""
    previous = list(range(len(hypothesis) + 1))
    for i, ref_word in enumerate(reference, start=1):
        current = [i] + [0] * len(hypothesis)
        for j, hyp_word in enumerate(hypothesis, start=1):
            current[j] = min(previous[j] + 1, current[j - 1] + 1, previous[j - 1] + (ref_word != hyp_word))
        previous = current
    return previous[-1]


def goal_or_none(text: str):
    try:
        return parse_goal(text)
    except ParseError:
        return None


def prompt_text(kind: str) -> str | None:
    """The decoder prompt: none, the default one of `narrated.demos.asr`, or that plus the catalogue's names."""
    if kind == "none":
        return None
    if kind == "default":
        return DEFAULT_PROMPT
    from narrated.sim.assets import catalogue

    names = sorted({name for spec in catalogue() for name in spec.names})
    return f"{DEFAULT_PROMPT} Objects: {', '.join(names)}."


def catalogue_goal(goal):
    """(asset of the subject, relation, asset of the object), or None when a phrase names no asset."""
    from narrated.sim.assets import lookup

    if goal is None:
        return None
    subject, obj = lookup(goal.subject), lookup(goal.object)
    return None if subject is None or obj is None else (subject.name, goal.relation, obj.name)


def recognise(wav: Path, duration: float, args: argparse.Namespace) -> tuple[list[Cue], list, float]:
    """The recognised utterances (corrected with --correct), their judgements (None without --drop), seconds."""
    from narrated.demos.asr_goals import decoder_hints, judge, judge_or_recover, split_narrations

    started = time.perf_counter()
    prompt, hotwords = decoder_hints() if args.hints else (prompt_text(args.prompt), None)
    hotwords = hotwords if args.hotwords else None
    options = {"cpu_threads": args.threads, "initial_prompt": prompt, "vad": not args.no_vad, "hotwords": hotwords}
    heard = transcribe_heard(wav, model=args.model, pause=args.pause, **options)
    args.recover = args.recover and args.drop  # the second reading is part of dropping uncertain goals
    if args.recover:  # two narrations run together are cut in two first
        heard = split_narrations(heard)
    scored = [(cue, [w.probability for w in words]) for cue, words in heard]
    cues = extend_cues([cue for cue, _ in scored], duration) if scored else []
    if args.recover:  # a second, vocabulary-primed n-best reading of each utterance left uncertain
        judgements = [judge_or_recover(wav, heard, cue.text, probabilities, min_probability=args.min_probability,
                                       model=args.model)
                      for cue, (heard, probabilities) in zip(cues, scored, strict=True)]
    else:
        judgements = [judge(cue.text, probabilities if args.drop else (), min_probability=args.min_probability,
                            correct=args.correct) for cue, (_, probabilities) in zip(cues, scored, strict=True)]
    seconds = time.perf_counter() - started
    if args.correct or args.recover:
        cues = [Cue(c.start, c.end, j.text) for c, j in zip(cues, judgements, strict=True)]
    return cues, (judgements if args.drop else [None] * len(cues)), seconds


def measure_script(cues: list[Cue], duration: float, wav: Path, args: argparse.Namespace) -> dict:
    """Recognise one spoken script and compare it with its cues."""
    recognised, judgements, seconds = recognise(wav, duration, args)
    truth_words = [w for cue in cues for w in tokenize(cue.text)]
    heard_words = [w for cue in recognised for w in tokenize(cue.text)]
    boundaries, goals, catalogue_goals, dropped = [], [], [], []
    for cue in cues:
        if recognised:
            boundaries.append(min(abs(r.start - cue.start) for r in recognised))
        overlap = [(min(r.end, cue.end) - max(r.start, cue.start), i) for i, r in enumerate(recognised)]
        best = max(overlap, key=lambda pair: pair[0], default=(0.0, None))[1]
        truth_goal = goal_or_none(cue.text)
        if truth_goal is not None:
            judged = judgements[best] if best is not None else None
            dropped.append(best is None or (judged is not None and judged.goal is None))
            heard = goal_or_none(recognised[best].text) if best is not None else None
            goals.append(heard == truth_goal)
            catalogue_goals.append(heard is not None and catalogue_goal(heard) == catalogue_goal(truth_goal))
    return {
        "errors": word_errors(truth_words, heard_words),
        "words": len(truth_words),
        "boundaries": boundaries,
        "goals": goals,
        "catalogue_goals": catalogue_goals,
        "dropped": dropped,
        "count_matches": len(recognised) == len(cues),
        "recovered": sum(bool(j and j.recovered) for j in judgements),
        "seconds": seconds,
    }


def report_goals(results: list[dict]) -> None:
    """Catalogue-goal accuracy over all utterances, and (with --drop) over those kept, and the fraction dropped."""
    rows = [(g, c, d) for r in results for g, c, d in zip(r["goals"], r["catalogue_goals"], r["dropped"], strict=True)]
    n = len(rows)
    print(f"goal as catalogue objects + relation: {sum(c for _, c, _ in rows)}/{n} = "
          f"{sum(c for _, c, _ in rows) / n:.1%}")
    kept = [(g, c) for g, c, d in rows if not d]
    print(f"dropped as uncertain: {n - len(kept)}/{n} = {(n - len(kept)) / n:.1%}")
    if kept:
        right = sum(c for _, c in kept)
        print(f"kept utterances: goal exact {sum(g for g, _ in kept)}/{len(kept)} = "
              f"{sum(g for g, _ in kept) / len(kept):.1%}; catalogue objects + relation "
              f"{right}/{len(kept)} = {right / len(kept):.3f}")
        print(f"goals (catalogue objects + relation): precision {right}/{len(kept)} = {right / len(kept):.3f}, "
              f"recall {right}/{n} = {right / n:.3f}; kept and exact over all {sum(g for g, _ in kept)}/{n} = "
              f"{sum(g for g, _ in kept) / n:.3f}")
    recovered = sum(r["recovered"] for r in results)
    if recovered:
        print(f"recovered by the second pass: {recovered} utterances")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scripts", type=int, default=6, help="narrated videos to synthesise")
    parser.add_argument("--utterances", type=int, default=10, help="utterances per video")
    parser.add_argument("--model", default=BUNDLED, help="faster-whisper model name or folder")
    parser.add_argument("--pause", type=float, default=DEFAULT_PAUSE, help="pause (s) that ends an utterance")
    parser.add_argument("--prompt", choices=("none", "default", "catalogue"), default="default", help="decoder prompt")
    parser.add_argument("--no-vad", action="store_true", help="decode without the voice-activity filter")
    parser.add_argument("--hints", action="store_true", help="prompt and hot words from object names and relations")
    parser.add_argument("--hotwords", action="store_true", help="with --hints: also faster-whisper hot words (slow)")
    parser.add_argument("--correct", action="store_true", help="repair recognised text against the lexicon")
    parser.add_argument("--drop", action="store_true", help="drop utterances whose goal is uncertain")
    parser.add_argument("--no-recover", dest="recover", action="store_false",
                        help="with --drop: drop uncertain utterances without reading them again (asr_goals.recover), "
                             "as ingest did before issue 23's second pass")
    parser.add_argument("--min-probability", type=float, default=DEFAULT_MIN_PROBABILITY,
                        help="with --drop: lowest word probability of a kept utterance")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)

    from narrated.demos.generate import speak_cues

    print(f"command: python benchmarks/asr_accuracy.py {' '.join(sys.argv[1:] if argv is None else argv)}".rstrip())
    rng = np.random.default_rng(args.seed)
    results, audio_seconds = [], 0.0
    with tempfile.TemporaryDirectory() as scratch:
        for number in range(args.scripts):
            cues, duration = narration_script(rng, args.utterances)
            wav = Path(scratch) / f"script_{number}.wav"
            speak_cues(cues, duration, wav, seed=args.seed + number)
            results.append(measure_script(cues, duration, wav, args))
            audio_seconds += duration
    errors, words = sum(r["errors"] for r in results), sum(r["words"] for r in results)
    boundaries = [b for r in results for b in r["boundaries"]]
    goals = [g for r in results for g in r["goals"]]
    asr_seconds = sum(r["seconds"] for r in results)
    print(
        f"model {args.model}; pause {args.pause} s; prompt {'hints' if args.hints else args.prompt}; "
        f"vad {not args.no_vad}; threads {args.threads}; correct {args.correct}; "
        f"drop {f'below p {args.min_probability:g}' if args.drop else False}; recover {args.recover}; seed {args.seed}"
    )
    print(f"audio: {args.scripts} scripts x {args.utterances} utterances, {audio_seconds:.0f} s in all")
    print(f"WER: {errors}/{words} = {errors / words:.3f}")
    if boundaries:
        print(
            f"boundary error (cue start to nearest recognised start): median {statistics.median(boundaries):.3f} s,"
            f" 90th percentile {np.percentile(boundaries, 90):.3f} s, max {max(boundaries):.3f} s"
        )
    print(f"scripts cut into as many utterances as cues: {sum(r['count_matches'] for r in results)}/{len(results)}")
    if goals:
        print(f"goal exact match through ASR (rule parser): {sum(goals)}/{len(goals)} = {sum(goals) / len(goals):.1%}")
        report_goals(results)
    print(
        f"recognition: {asr_seconds:.1f} s for {audio_seconds:.0f} s of audio"
        f" ({audio_seconds / asr_seconds:.1f}x real time)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
