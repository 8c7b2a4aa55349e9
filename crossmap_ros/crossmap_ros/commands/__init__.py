"""Sub-commands of the `crossmap` console command, one module per verb.

Each module exposes `register(subparsers)`, which adds its parser and sets `func` to a callable
taking the parsed namespace and returning an exit code.
"""

VERBS: tuple[str, ...] = ("world", "train", "eval", "describe", "export_model", "bench", "demo")
