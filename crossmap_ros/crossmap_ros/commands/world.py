"""`crossmap world`: make, show, describe and featurise worlds.

Sub-commands: `make` and `show` (the procedural house generator, `crossmap_ros.world.procedural`,
imported only when used), `geometry-features` (connectivity-only panorama features for real
graphs), `robustness` (rewritten copies of a split, world/robustness.py) and `stats` (JSON
statistics of a world or of real data).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add `crossmap world` and its sub-commands."""
    parser = subparsers.add_parser("world", help="make, show and inspect worlds (graphs, R2R, features)")
    parser.set_defaults(func=lambda args: _help(parser))
    commands = parser.add_subparsers(dest="world_command", metavar="COMMAND")

    make = commands.add_parser("make", help="generate the procedural world into a directory")
    make.add_argument("--out", type=Path, required=True, help="world directory to write")
    make.add_argument("--seed", type=int, default=None, help="generator seed (default: the default world's)")
    make.add_argument("--houses", type=int, default=None, help="number of houses (default: the default world's)")
    make.set_defaults(func=_make)

    show = commands.add_parser("show", help="draw one house of a procedural world to an image")
    show.add_argument("--world", type=Path, required=True)
    show.add_argument("--scan", required=True, help="house (scan) id")
    show.add_argument("--out", type=Path, required=True, help="image file to write (e.g. house.png)")
    show.add_argument("--path-id", default=None, help="highlight this R2R path_id of the house")
    show.add_argument("--split", default="val_unseen", help="R2R split holding --path-id")
    show.set_defaults(func=_show)

    geo = commands.add_parser("geometry-features", help="panorama features from connectivity alone, as R2R TSV")
    geo.add_argument("--connectivity", type=Path, required=True, help="directory of <scan>_connectivity.json")
    geo.add_argument("--out", type=Path, required=True, help="TSV file to write")
    geo.add_argument("--scans", nargs="+", default=None, help="scan ids (default: scans.txt or all files)")
    geo.add_argument("--quiet", action="store_true", help="no progress bar")
    geo.set_defaults(func=_geometry_features)

    real = commands.add_parser("link-r2r", help="a world over the real Matterport graphs + R2R, linked in place")
    real.add_argument("--data", type=Path, required=True, help="the shared data folder (matterport/, r2r/)")
    real.add_argument("--out", type=Path, required=True, help="world directory to write (links + our features)")
    real.add_argument("--features", type=Path, default=None,
                      help="your panorama features instead of the geometry ones: the R2R ResNet TSV "
                           "(scanId, viewpointId, image_w, image_h, vfov, features) or an HDF5 file with one "
                           "(36, D) dataset per <scan>_<viewpoint> (HAMT/DUET); converted once into a "
                           "memory-mapped features/panorama.npy")
    real.add_argument("--features-dtype", choices=("float16", "float32"), default="float16",
                      help="how --features are stored (float16: half the memory; default)")
    real.set_defaults(func=_link_r2r)

    robust = commands.add_parser("robustness", help="rewritten copies of a split (speech-style, polite, synonyms)")
    robust.add_argument("--world", type=Path, required=True, help="world directory to rewrite a split of")
    robust.add_argument("--out", type=Path, required=True, help="linked world to write (the copies are extra splits)")
    robust.add_argument("--split", default="val_unseen")
    robust.add_argument("--checkpoint", type=Path, help="also score this navigator on the split and every copy")
    robust.add_argument("--device", default="cpu")
    robust.set_defaults(func=_robustness)

    stats = commands.add_parser("stats", help="print JSON statistics of a world (or of real data)")
    source = stats.add_mutually_exclusive_group(required=True)
    source.add_argument("--world", type=Path, help="world directory (with world.json)")
    source.add_argument("--connectivity", type=Path, help="connectivity directory (with --r2r)")
    stats.add_argument("--r2r", type=Path, help="R2R directory of R2R_<split>.json (with --connectivity)")
    stats.set_defaults(func=_stats)


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def _make(args: argparse.Namespace) -> int:
    from crossmap_ros.outputs import check_output_dir
    from crossmap_ros.world.procedural import DEFAULT_HOUSES, DEFAULT_SEED, generate_world
    from crossmap_ros.world.procedural.generate import check_replaceable

    check_output_dir(check_replaceable(args.out).resolve().parent)
    seed = DEFAULT_SEED if args.seed is None else args.seed
    houses = DEFAULT_HOUSES if args.houses is None else args.houses
    summary = generate_world(args.out, seed=seed, houses=houses)
    print(f"wrote world to {args.out} (seed {seed}, {houses} houses, {summary.seconds:.1f} s)")
    return 0


def _show(args: argparse.Namespace) -> int:
    from crossmap_ros.outputs import check_output_file
    from crossmap_ros.world.procedural import draw_house
    from crossmap_ros.world.r2r import load_r2r

    check_output_file(args.out)
    path = None
    if args.path_id is not None:
        split_file = args.world / "r2r" / f"R2R_{args.split}.json"
        episodes = {str(e.path_id): e for e in load_r2r(split_file)}
        if args.path_id not in episodes:
            raise ValueError(f"{split_file}: no path_id {args.path_id!r}")
        episode = episodes[args.path_id]
        if episode.scan != args.scan:
            raise ValueError(f"path_id {args.path_id} is in scan {episode.scan}, not {args.scan}")
        path = list(episode.path)
    draw_house(args.world, args.scan, args.out, path=path)
    print(f"wrote {args.out}")
    return 0


def _geometry_features(args: argparse.Namespace) -> int:
    from crossmap_ros.outputs import atomic_file, check_output_file
    from crossmap_ros.world.geometry_features import GEOMETRY_FEATURE_DIM, write_geometry_features

    check_output_file(args.out)
    start = time.perf_counter()
    with atomic_file(args.out) as tmp:
        count = write_geometry_features(args.connectivity, tmp, args.scans, progress=not args.quiet)
    elapsed = time.perf_counter() - start
    print(f"wrote {count} viewpoints x 36 views x {GEOMETRY_FEATURE_DIM} features to {args.out} in {elapsed:.1f} s")
    return 0


def _link_r2r(args: argparse.Namespace) -> int:
    from crossmap_ros.outputs import check_output_dir
    from crossmap_ros.world.real_world import link_real_world

    check_output_dir(args.out)
    meta = link_real_world(args.data, args.out, features=args.features, features_dtype=args.features_dtype)
    print(f"wrote {meta}")
    return 0


def _robustness(args: argparse.Namespace) -> int:
    from crossmap_ros.world.robustness import write_robustness_world

    for name, path in write_robustness_world(args.world, args.out, args.split).items():
        print(f"wrote split {name}: {path}")
    if args.checkpoint is not None:
        from crossmap_ros.eval.rollouts.robustness import robustness_table, score_robustness

        report = score_robustness(args.out, args.checkpoint, args.split, args.device)
        (args.out / "robustness.json").write_text(json.dumps(report, indent=1))
        print(robustness_table(report))
    return 0


def _stats(args: argparse.Namespace) -> int:
    from crossmap_ros.world.world import World, world_statistics

    if args.world is not None:
        world = World.load(args.world, with_features=False)
    else:
        if args.r2r is None:
            raise ValueError("--connectivity needs --r2r")
        world = World.from_parts(args.connectivity, args.r2r)
    print(json.dumps(world_statistics(world), indent=2))
    return 0
