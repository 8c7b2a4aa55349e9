"""`crossmap demo`: the whole stack end to end on the embedded world, with ROS 2 nodes as processes.

1. the embedded procedural world is generated into the cache if absent;
2. a demo CMT + CrossMap Speaker is trained by DBT into the cache if absent (time-boxed);
3. map_server, navigator and speaker start as three separate processes;
4. three val_unseen instructions are sent through the FollowInstruction action: each step, the
   outcome (success = final node within 3 m of the goal, NE) and the speaker's description of the
   driven path beside the original instruction are printed;
5. the trajectories are drawn to a PNG. Later runs reuse the cache.

The cache is `artifacts/demo/` in a source checkout (git-ignored), else ~/.cache/crossmap_ros/demo.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

SUCCESS_RADIUS_M = 3.0
DEMO_EPISODES = 3


class DemoError(RuntimeError):
    """Something the demo needs is missing or failed; the message says what to do."""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="train (once) and run the ROS 2 stack on three instructions",
                                   description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cache", type=Path, default=None, help="cache folder (world, model)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default CACHE/output)")
    parser.add_argument("--episodes", type=int, default=DEMO_EPISODES, help="val_unseen instructions to run")
    parser.add_argument("--train-minutes", type=float, default=8.0,
                        help="time box of the demo model's training loop (first run only)")
    parser.add_argument("--device", default="cpu", help="torch device of the nodes and the training")
    parser.set_defaults(func=run)


def default_cache() -> Path:
    """artifacts/demo in a source checkout (next to .git), else ~/.cache/crossmap_ros/demo."""
    repo = Path(__file__).resolve().parents[3]
    if (repo / ".git").exists() and (repo / "crossmap_interfaces").is_dir():
        return repo / "artifacts" / "demo"
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "crossmap_ros" / "demo"


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except DemoError as error:
        print(f"crossmap demo: error: {error}", file=sys.stderr)
        return 1


def _run(args: argparse.Namespace) -> int:
    started = time.monotonic()
    _check_dependencies()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    cache = (args.cache or default_cache()).expanduser().resolve()
    out = (args.out or cache / "output").expanduser().resolve()
    out.mkdir(parents=True, exist_ok=True)
    world_dir = _ensure_world(cache / "world")
    cmt_dir, speaker_dir = _ensure_model(cache / "model", world_dir, args.train_minutes, args.device)

    from crossmap_ros.world.world import World

    world = World.load(world_dir)
    episodes = _pick_episodes(world, args.episodes)
    print(f"[demo] nodes starting (logs in {out / 'logs'})", flush=True)
    runs = _run_nodes(world_dir, cmt_dir, speaker_dir, episodes, world, out, args.device)
    png = _draw(world, runs, out / "trajectories.png")
    successes = sum(r["success"] for r in runs)
    print(f"\n[demo] {successes}/{len(runs)} reached the goal; trajectories: {png}")
    print(f"[demo] done in {time.monotonic() - started:.0f} s")
    return 0


# -- preparation ---------------------------------------------------------------------------------
def _check_dependencies() -> None:
    needs = [
        ("rclpy", "ROS 2 Jazzy Python (rclpy) is not importable: run `bash scripts/setup.sh`"),
        ("crossmap_interfaces.action", "crossmap_interfaces is not built: run `bash scripts/setup.sh`"),
        ("torch", "PyTorch is missing: run `bash scripts/setup.sh` (installs the CPU wheel)"),
        ("matplotlib", "matplotlib is missing: pip install matplotlib"),
        ("crossmap_ros.model.describe", "the speaker (model/describe.py) is missing from this checkout"),
        ("crossmap_ros.train.dbt", "the DBT trainer (train/dbt.py) is missing from this checkout"),
        ("crossmap_ros.world.procedural", "the procedural world generator is missing from this checkout"),
    ]
    for module, message in needs:
        try:
            importlib.import_module(module)
        except ImportError as error:
            raise DemoError(f"{message} ({error})") from None


def _ensure_world(world_dir: Path) -> Path:
    if (world_dir / "world.json").is_file():
        print(f"[demo] world: cached {world_dir}")
        return world_dir
    from crossmap_ros.world.procedural import DEFAULT_HOUSES, DEFAULT_SEED, generate_world

    print(f"[demo] world: generating the embedded world ({DEFAULT_HOUSES} houses, seed {DEFAULT_SEED}) "
          f"into {world_dir}", flush=True)
    tmp = world_dir.with_name(world_dir.name + ".tmp")
    summary = generate_world(tmp, seed=DEFAULT_SEED, houses=DEFAULT_HOUSES, progress=False)
    tmp.rename(world_dir)
    print(f"[demo] world: done in {summary.seconds:.0f} s")
    return world_dir


def demo_dbt_config() -> Any:
    """A DBT run sized for ~10 minutes on 2 CPU cores (small CMT and CMS, few updates)."""
    from crossmap_ros.train.dbt_config import dbt_preset

    return dbt_preset("ablation", pretrain_updates=80, epochs=2, epoch_updates=40, batch_size=24,
                      speaker_batch_size=24, gt_paths_per_epoch=48, aug_paths_per_epoch=64,
                      eval_episodes=60, eval_paths=24, final_episodes=120, final_paths=40,
                      checkpoint_every=40)


def _model_dirs(model_dir: Path) -> tuple[Path, Path] | None:
    """(CMT, speaker) checkpoints of a finished run, else of the last checkpoint of a time-boxed one."""
    for cmt, speaker in ((model_dir / "cmt", model_dir / "cmt" / "speaker"),
                         (model_dir / "last" / "cmt", model_dir / "last" / "speaker")):
        if (cmt / "config.json").is_file() and (speaker / "config.json").is_file():
            return cmt, speaker
    return None


def _ensure_model(model_dir: Path, world_dir: Path, minutes: float, device: str) -> tuple[Path, Path]:
    found = _model_dirs(model_dir)
    if found is not None:
        print(f"[demo] model: cached {found[0]}")
        return found
    from crossmap_ros.train.dbt import DBTRun

    config = demo_dbt_config()
    print(f"[demo] model: training a demo CMT + CMS by DBT ({config.updates} updates, at most "
          f"{minutes:.0f} min of training, 1 thread) into {model_dir}", flush=True)
    tic = time.monotonic()
    DBTRun(config, world_dir, model_dir, device=device, max_minutes=minutes, progress=False, threads=1).run()
    found = _model_dirs(model_dir)
    if found is None:
        raise DemoError(f"training wrote no usable checkpoint into {model_dir}")
    print(f"[demo] model: trained in {time.monotonic() - tic:.0f} s -> {found[0]}")
    return found


def _pick_episodes(world: Any, count: int) -> list[Any]:
    """The first `count` val_unseen episodes of distinct houses (fixed, so runs compare)."""
    chosen, scans = [], set()
    for episode in world.split("val_unseen"):
        if episode.scan not in scans and episode.instructions:
            chosen.append(episode)
            scans.add(episode.scan)
        if len(chosen) == count:
            return chosen
    if not chosen:
        raise DemoError("the world has no val_unseen episodes")
    return chosen


# -- the ROS part --------------------------------------------------------------------------------
def _run_nodes(world_dir: Path, cmt_dir: Path, speaker_dir: Path, episodes: Sequence[Any], world: Any,
               out: Path, device: str) -> list[dict[str, Any]]:
    from crossmap_ros.nodes.client import CrossMapClient, ServerUnavailable
    from crossmap_ros.nodes.launching import NodeProcess

    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    config = Path(__file__).resolve().parents[2] / "config" / "crossmap.yaml"
    params_file = config if config.is_file() else None
    first = episodes[0]
    common = {"world": str(world_dir), "checkpoint": str(cmt_dir), "device": device}
    specs = {
        "map_server": {**common, "scan": first.scan, "start_node": first.path[0]},
        "navigator": {**common, "max_steps": 15},
        "speaker": {**common, "speaker_checkpoint": str(speaker_dir)},
    }
    processes = [NodeProcess(name, params, params_file, log_path=logs / f"{name}.log")
                 for name, params in specs.items()]
    try:
        with CrossMapClient("crossmap_demo") as client:
            try:
                client.wait_until_ready(timeout_s=180)
            except ServerUnavailable as error:
                raise DemoError(f"{error}\n{_dead_nodes(processes)}") from None
            return [_run_episode(client, world, episode, i + 1) for i, episode in enumerate(episodes)]
    finally:
        for process in processes:
            process.stop()


def _dead_nodes(processes: Sequence[Any]) -> str:
    lines = []
    for process in processes:
        state = "running" if process.running else f"exited with {process.process.returncode}"
        tail = "\n    ".join(process.log_text().strip().splitlines()[-5:])
        lines.append(f"  {process.name}: {state}; log {process.log_path}:\n    {tail}")
    return "\n".join(lines)


def _run_episode(client: Any, world: Any, episode: Any, number: int) -> dict[str, Any]:
    from crossmap_ros.nodes.common import ros_yaw

    instruction = episode.instructions[0]
    graph = world.graphs[episode.scan]
    print(f"\n[demo] episode {number}: {episode.scan}, path_id {episode.path_id}, "
          f"{len(episode.path) - 1} reference moves, {episode.distance:.1f} m")
    print(f"  instruction: {instruction}")
    reset = client.reset_robot(episode.path[0], episode.scan, ros_yaw(episode.heading))
    if not reset.success:
        raise DemoError(f"topo_map_server could not place the robot: {reset.message}")

    def show(feedback: Any) -> None:
        chosen = feedback.next_node_id or "STOP"
        print(f"  step {feedback.step:2d}: {feedback.current_node_id[:8]} -> {chosen[:8]:8s} "
              f"p={feedback.probability:.2f} (STOP {feedback.stop_probability:.2f})", flush=True)

    result = client.follow(instruction, on_feedback=show, timeout_s=300)
    if result is None:
        raise DemoError("the navigator rejected the goal (see logs/navigator.log)")
    path = list(result.path)
    error = graph.distance(path[-1], episode.path[-1]) if path else float("inf")
    success = error < SUCCESS_RADIUS_M
    print(f"  outcome: {'SUCCESS' if success else 'failure'} | NE {error:.2f} m | "
          f"{len(path) - 1} moves, {result.path_length:.1f} m | ended: {result.message}")
    description = client.describe_path([])
    said = description.instruction if description.success else f"(speaker failed: {description.message})"
    print(f"  human  : {instruction}\n  speaker: {said}")
    return {"episode": episode, "path": path, "success": success, "error": error, "described": said}


def _draw(world: Any, runs: Sequence[dict[str, Any]], png: Path) -> Path:
    """Each episode's house graph, reference path (green) and driven path (red) side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(runs), figsize=(6 * len(runs), 6), squeeze=False)
    for ax, run_info in zip(axes[0], runs):
        episode = run_info["episode"]
        graph = world.graphs[episode.scan]
        for a, b in graph.graph.edges:
            pa, pb = graph.position(a), graph.position(b)
            ax.plot([pa[0], pb[0]], [pa[1], pb[1]], color="#bbbbbb", lw=0.6, zorder=1)
        for path, color, label in ((episode.path, "#2ca02c", "reference"), (run_info["path"], "#d62728", "driven")):
            xy = [graph.position(vp) for vp in path]
            ax.plot([p[0] for p in xy], [p[1] for p in xy], color=color, lw=2.2, marker="o", ms=3,
                    label=label, zorder=3)
        start, goal = graph.position(episode.path[0]), graph.position(episode.path[-1])
        ax.scatter([start[0]], [start[1]], s=80, color="black", zorder=4, label="start")
        ax.add_patch(plt.Circle((goal[0], goal[1]), SUCCESS_RADIUS_M, color="#2ca02c", alpha=0.12, zorder=0))
        verdict = "success" if run_info["success"] else "failure"
        ax.set_title(f"{episode.scan} #{episode.path_id}: {verdict}, NE {run_info['error']:.1f} m", fontsize=10)
        ax.set_aspect("equal")
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return png
