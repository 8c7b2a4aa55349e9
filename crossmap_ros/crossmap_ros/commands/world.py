"""`crossmap world`: make, show, describe and featurise worlds.

Sub-commands: `make` and `show` (the procedural house generator, `crossmap_ros.world.procedural`,
imported only when used), `geometry-features` (connectivity-only panorama features for real
graphs) and `stats` (JSON statistics of a world or of real data).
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
    real.set_defaults(func=_link_r2r)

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
    from crossmap_ros.world.procedural import DEFAULT_HOUSES, DEFAULT_SEED, generate_world

    seed = DEFAULT_SEED if args.seed is None else args.seed
    houses = DEFAULT_HOUSES if args.houses is None else args.houses
    summary = generate_world(args.out, seed=seed, houses=houses)
    print(f"wrote world to {args.out} (seed {seed}, {houses} houses, {summary.seconds:.1f} s)")
    return 0


def _show(args: argparse.Namespace) -> int:
    from crossmap_ros.world.procedural import draw_house
    from crossmap_ros.world.r2r import load_r2r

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
    from crossmap_ros.world.geometry_features import GEOMETRY_FEATURE_DIM, write_geometry_features

    start = time.perf_counter()
    count = write_geometry_features(args.connectivity, args.out, args.scans, progress=not args.quiet)
    elapsed = time.perf_counter() - start
    print(f"wrote {count} viewpoints x 36 views x {GEOMETRY_FEATURE_DIM} features to {args.out} in {elapsed:.1f} s")
    return 0


def _link_r2r(args: argparse.Namespace) -> int:
    from crossmap_ros.world.real_world import link_real_world

    print(f"wrote {link_real_world(args.data, args.out)}")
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
