"""The argument checks of `PlaceObjectEnv`: the rules `narrated train-policy` checks its flags with
(`narrated.errors.check_arguments`), so the Python API refuses what the CLI refuses, and a closed env says so.

Every refusal is a `narrated.errors.ConfigError` (a `ValueError`) naming the argument; a size that cannot be
simulated (``synthesis_samples=10**9``) is refused here, before anything is allocated.
"""

from __future__ import annotations

from typing import Any

from gymnasium.error import ClosedEnvironmentError

from narrated.errors import ConfigError, check_arguments

BOX_SOURCES = ("projected", "render")
RENDER_MODES = (None, "rgb_array")
REWARD_NAMES = ("oracle", "learned", "learned-dense")


def check_env_arguments(*, obs_mode: Any, split: Any, reward: Any, shaped: Any, synthesis_samples: Any,
                        render_mode: Any, box_source: Any, shaping_scale: Any, progress_scale: Any, task: Any,
                        relations: tuple[str, ...] | None) -> None:
    """Raise `ConfigError` for the first `PlaceObjectEnv` argument out of its range (see its docstring)."""
    check_arguments({"obs_mode": "obs"}, obs_mode=obs_mode, split=split, synthesis_samples=synthesis_samples,
                    shaping_scale=shaping_scale, progress_scale=progress_scale)
    if isinstance(reward, str):
        check_arguments(reward=reward)
    elif not (callable(getattr(reward, "goal", None)) and callable(getattr(reward, "success", None))):
        raise ConfigError(f"reward must be one of {', '.join(map(repr, REWARD_NAMES))} or a RewardProvider (with "
                          f"goal() and success(), narrated.policy.rewards), got {reward!r}")
    if type(shaped).__name__ not in ("bool", "bool_"):  # 'false' is a true string: refuse it, not read it
        raise ConfigError(f"shaped must be True or False, got {shaped!r}")
    if render_mode not in RENDER_MODES:
        raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
    if box_source not in BOX_SOURCES:
        raise ConfigError(f"box_source must be one of {', '.join(BOX_SOURCES)}, got {box_source!r}")
    if task is not None and task.relation not in (relations or ("in",)):
        raise ConfigError(f"the task asks for {task.relation!r}, which relations={relations!r} leaves out")


def check_open(scene: object, call: str) -> None:
    """Raise gymnasium's `ClosedEnvironmentError` when the env's simulator is gone (`close()` was called)."""
    if scene is None:
        raise ClosedEnvironmentError(f"{call}() on a closed env: close() released its simulator; make a new env")
