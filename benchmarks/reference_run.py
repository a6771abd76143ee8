"""Ship a finished `narrated reproduce --full` as the package's reference run (narrated/report/reference_run.json).

Reads OUT/stages/*/stage.json of the run (Table 1, Table 2, Table 2b cells; the stages' wall times), adds the
command, this checkout's commit, the date, the machine and the seeds, and writes the JSON the report draws
beside a quick run's cells (`narrated.report.reference`). Run it only on a run made at the final code:

    python benchmarks/reference_run.py outputs/reproduce_full --command "narrated reproduce --full" \
        --machine "2-core shared CPU VM" --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import datetime
import subprocess
import sys
from pathlib import Path

from narrated.demos.format import write_json
from narrated.report.reference import REFERENCE_RUN, load_reference, reference_json


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the reproduce run's --out folder (holding stages/)")
    parser.add_argument("--command", required=True, help="the exact command that made the run")
    parser.add_argument("--machine", required=True, help="the machine it ran on, in words (cores, load)")
    parser.add_argument("--seeds", type=int, nargs="+", required=True, help="the seeds of its cells")
    parser.add_argument("--to", type=Path, default=REFERENCE_RUN, help="where to write (default: the package's)")
    args = parser.parse_args()
    if not (args.out / "stages").is_dir():
        sys.exit(f"reference_run: error: {args.out} has no stages/ folder; give a reproduce run's --out")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d")
    made = reference_json(args.out, args.command, commit or "unknown", date, args.machine, args.seeds)
    if not made["cells"]:
        sys.exit(f"reference_run: error: {args.out}/stages holds no finished rewards, policies or relations stage")
    write_json(args.to, made)
    print(load_reference(args.to).describe(), "->", args.to)


if __name__ == "__main__":
    main()
