"""Quality of the fast path (not a test): one training run on the reference encoder or on the default path.

The pruned encoder equals the reference one to 1e-5 in fp32 (test_model_fast_path.py), and the
default precision is `auto`; this runs the same recipe, seed and updates on either, so two run
folders compare at equal updates (their eval.csv, their results.json):

    .venv/bin/python bench/quality_paths.py --path reference --world artifacts/world --out artifacts/quality/reference
    .venv/bin/python bench/quality_paths.py --path default --world artifacts/world --out artifacts/quality/default

`reference` swaps the CMT's step encoder for `model/reference.py`'s (every token through every
layer, padding kept) in fp32; `default` is `crossmap train`'s own path (precision auto). Other
arguments go to `crossmap train` unchanged (e.g. `--config small --updates 1000 --resume`).
"""

from __future__ import annotations

import argparse
import sys

from crossmap_ros.cli import main as crossmap
from crossmap_ros.model.cmt import CrossMapTransformer
from crossmap_ros.model.reference import reference_encode_step


def use_reference_encoder() -> None:
    """Every CMT this process builds encodes steps the straightforward way."""
    CrossMapTransformer._encode_step = reference_encode_step
    CrossMapTransformer._drop_padding_columns = staticmethod(lambda input_ids, mask: (input_ids, mask))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--path", required=True, choices=("reference", "default"))
    args, train_args = parser.parse_known_args()
    if args.path == "reference":
        use_reference_encoder()
        train_args = [*train_args, "--precision", "fp32"]
    return crossmap(["train", *train_args])


if __name__ == "__main__":
    sys.exit(main())
