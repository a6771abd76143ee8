"""The commands' configs: one frozen dataclass per command, in a module that imports almost nothing.

Pattern: ``narrated.config.<command>`` (``generate``, ``train_policy``, ``pretrain``, ...) defines that
command's ``Config``; the command's own module (``narrated.demos.generate``, ...) re-exports it
(``from narrated.config.generate import Config``), so ``from narrated.demos.generate import Config`` keeps
working. A config module imports only the standard library, `typing`, `narrated.errors`, `tyro.conf`
(positional arguments) and other ``narrated.config`` modules, never torch, PyBullet or NumPy: `narrated.cli`
imports every config to build its parser, and the command's module (with its heavy dependencies at the
top) only when that command runs. Checks that need another part of the package import it inside
``validate()``, which runs only once a command was chosen.

Shared pieces: `narrated.config.choices` (the `Literal` choice types), `narrated.config.relation_training`
(the relation module's training and model settings that ``pretrain`` and ``finetune`` nest).
"""
