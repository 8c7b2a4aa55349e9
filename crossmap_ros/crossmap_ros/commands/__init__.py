"""Sub-commands of the `crossmap` console command, one module per verb.

Each module of VERBS exposes `register(subparsers)`, which adds its parser and sets `func` to a
callable taking the parsed namespace and returning an exit code. `train_dbt` and `train_speaker`
hold the flags and dispatch of `crossmap train --phase dbt|speaker`; `python -m
crossmap_ros.commands.train` is what torchrun starts in every process.
"""

VERBS: tuple[str, ...] = ("world", "train", "eval", "describe", "export_model", "bench", "demo")
