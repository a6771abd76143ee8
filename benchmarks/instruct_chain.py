"""Chains of goals from one sentence (issue 22): wall time of a 5-goal instruction, and goals completed in a row.

``--time``: `narrated instruct` on a 5-goal sentence with ``--video``, run as a user runs it (a fresh
process, the shipped policy and reward detector), wall clock measured around the process.

``--chains N``: N random chains of 5 goals per split (seen / unseen objects), each over its own held-out
layout (test-range seeds), the goals joined into one sentence with varied connectives (then, and then,
after that, next, a full stop, a pronoun for a subject moved twice in a row); each chain run open loop
(``--retries 0``) and closed loop (``--retries 2``) with the shipped policy and reward detector. Reported:
average consecutive goals completed by the ground-truth rule (of 5; CALVIN's measure), full-chain
success, per-step success, and sentences whose goals did not parse as intended. The policy places, the
detector judges, the rule only scores.

    .venv/bin/python benchmarks/instruct_chain.py --time
    .venv/bin/python benchmarks/instruct_chain.py --chains 10 [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

FIVE_GOALS = ("put the duck in the red box, then put the orange to the left of the blue bowl, after that put the "
              "cube behind the red box, next put the lego in the blue bowl, and finally put the ball in front of the "
              "blue bowl")
CONNECTIVES = (", then ", " and then ", ". after that, ", ", next ", ". ")
PHRASES = {"in": "in", "on": "on", "behind": "behind", "in front of": "in front of", "left of": "to the left of",
           "right of": "to the right of"}
VERBS = ("put", "place", "move", "set")
#: (references, subjects) a chain draws from, per split: two references the region holds, three subjects.
POOLS = {"seen": (("box", "bowl", "book", "tray"), ("duck", "cube", "lego", "ball", "orange", "mug")),
         "unseen": (("basket", "board"), ("can", "teddy", "domino", "jenga"))}


def time_five_goals(out: Path) -> None:
    video = out / "five_goals.mp4"
    command = [str(Path(sys.executable).parent / "narrated"), "instruct", FIVE_GOALS, "--video", str(video)]
    start, before = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(command, capture_output=True, text=True)
    wall, after = time.perf_counter() - start, resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    print(done.stdout.strip() or done.stderr.strip())
    print(f"wall time: {wall:.1f} s for 5 goals with --video (target <= 30 s), CPU {cpu:.1f} s, load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; exit {done.returncode}")


def random_chain(split: str, rng: np.random.Generator):
    """Five goals (subject, relation, reference) over 2 references and 3 subjects of a split, and their sentence."""
    from narrated.policy.envs.tasks import refusal

    references, subjects = POOLS[split]
    refs = list(rng.choice(references, size=2, replace=False))
    subs = list(rng.choice(subjects, size=3, replace=False))
    goals = []
    while len(goals) < 5:
        subject, reference = str(rng.choice(subs)), str(rng.choice(refs))
        relation = str(rng.choice(list(PHRASES)))
        if refusal(subject, relation, reference) is None:
            goals.append((subject, relation, reference))
    clauses = []
    for index, (subject, relation, reference) in enumerate(goals):
        verb = VERBS[int(rng.integers(len(VERBS)))]
        same = index > 0 and goals[index - 1][0] == subject
        clauses.append(f"{verb} {'it' if same else 'the ' + subject} {PHRASES[relation]} the {reference}")
    sentence = clauses[0]
    for clause in clauses[1:]:
        sentence += CONNECTIVES[int(rng.integers(len(CONNECTIVES)))] + clause
    return goals, sentence


def chains(count: int, seed: int) -> None:
    from narrated.config.instruct import Config, InstructionError
    from narrated.policy.chain import plan, run_chain
    from narrated.policy.checkpoint import load_policy
    from narrated.policy.instruct import DEFAULT_POLICY
    from narrated.policy.rewards import load_detector

    policy, scorer = load_policy(DEFAULT_POLICY), load_detector()
    for split in ("seen", "unseen"):
        rng = np.random.default_rng([seed, split == "unseen"])
        rows = {0: [], 2: []}
        misparsed = refused = 0
        for index in range(count):
            goals, sentence = random_chain(split, rng)
            try:
                planned = [(g.subject.split()[-1], g.relation, g.reference.split()[-1]) for g in plan(sentence)]
            except InstructionError as error:
                planned = str(error)
            if planned != goals:
                misparsed += 1
                print(f"  misparsed: {sentence!r} -> {planned}")
            for retries in rows:
                try:
                    result = run_chain(Config(sentence, seed=seed * 1000 + index, retries=retries), policy, scorer)
                except InstructionError as error:  # no layout: reported apart, not a policy failure
                    print(f"  refused: {sentence!r}: {error}")
                    refused += retries == 0
                    continue
                steps = [s.verdict.rule for s in result.steps]
                rows[retries].append((result.completed("rule"), steps))
                print(f"  {split} retries={retries} completed {result.completed('rule')}/5 "
                      f"(tries {[s.attempts for s in result.steps]}): {sentence}", flush=True)
        for retries, runs in rows.items():
            completed = np.array([c for c, _ in runs])
            per_step = np.mean([ok for _, steps in runs for ok in steps])
            loop = "closed loop (--retries 2)" if retries else "open loop (--retries 0)"
            print(f"{split}, {loop}: average completed {completed.mean():.2f} of 5 (min {completed.min()}, "
                  f"max {completed.max()}), full chains {np.mean(completed == 5):.2f}, per-step success "
                  f"{per_step:.3f}, over {len(runs)} chains laid out of {count} ({refused} refused: no layout; "
                  f"{misparsed} misparsed)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time", action="store_true", help="time a 5-goal instruction with --video")
    parser.add_argument("--chains", type=int, default=0, help="random 5-goal chains per split")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("/tmp/instruct_chain"))
    args = parser.parse_args()
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
    args.out.mkdir(parents=True, exist_ok=True)
    if args.time:
        time_five_goals(args.out)
    if args.chains:
        chains(args.chains, args.seed)


if __name__ == "__main__":
    main()
