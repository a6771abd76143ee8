"""`narrated export`: write a narrated-demonstration dataset in a format other robot-learning tools open.

``--format lerobot`` writes a LeRobot dataset of codebase version v3.0 (`narrated.demos.lerobot`): one
episode per narrated demonstration, its task the sentence, the camera's video (H.264, stream-copied),
``observation.state`` (gripper, then each object's pose and box), ``action`` (the teacher's gripper
command) and the parsed goal and ground-truth relations as extra columns. docs/datasets.md has the
mapping. The folder is built beside ``--out`` and renamed into place at the end, so a failed export
leaves nothing at ``--out``.
"""

from __future__ import annotations

from typing import Any

from narrated.config.export import Config
from narrated.demos.lerobot_export import export_lerobot
from narrated.errors import check_fields


def run(config: Config) -> None:
    """Export and print a summary; what the source lacks is said, not hidden."""
    summary = export(config)
    print(f"wrote {summary['out']}: LeRobot v3.0, {summary['episodes']} episodes (one per demonstration), "
          f"{summary['frames']} frames, {summary['tasks']} tasks, {summary['videos']} videos; "
          f"{summary['unparsed']} sentences not parsed into a goal")
    for lack in summary["lacking"]:
        print(f"note: the dataset lacks {lack}")


def export(config: Config) -> dict[str, Any]:
    """Export `config.data` to `config.out` in `config.format`.

    Returns:
        ``out``, ``episodes``, ``frames``, ``tasks``, ``videos``, ``unparsed``, ``lacking``.

    Raises:
        narrated.demos.lerobot.LeRobotError: `out` holds files, or the dataset cannot be represented.
        narrated.demos.format.DatasetError: `data` is not a readable dataset.
    """
    check_fields(config)  # the Literal --format too: tyro checks it on the command line only
    config.validate()
    return export_lerobot(config.data, config.out, config.overwrite, config.keyframe_interval)
