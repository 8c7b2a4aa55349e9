"""`crossmap demo`: the whole stack end to end on the embedded world, with ROS 2 nodes as processes.

1. the embedded procedural world is generated into the cache if absent;
2. the model is the shipped one (crossmap_ros/weights/embedded, model/shipped.py); with --retrain
   (or when no model is shipped) a demo CMT + CrossMap Speaker is trained by DBT into the cache
   if absent (time-boxed);
3. map_server, navigator and speaker start as separate processes; with --robot sim the robot is
   driven through poses and tf instead (graph_localizer, waypoint_bridge and the kinematic
   robot_sim replace map_server's simulated robot: the loop a real robot with Nav2 runs);
4. N val_unseen instructions (default 5, picked by PICK_RULE) are sent through the
   FollowInstruction action: each step, the outcome (success = final node within 3 m of the goal,
   NE) and the speaker's description of the driven path beside the original instruction are
   printed, then one overall line;
5. the trajectories are drawn over the house plans (rooms, walls, doors) to a PNG. Later runs
   reuse the cache.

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

from crossmap_ros.eval.success import SUCCESS_DISTANCE

DEMO_EPISODES = 5
SIM_SPEED_MPS = 3.0  # --robot sim: fast enough for a quick demo, slow enough to see it drive in RViz
PICK_RULE = "the first instruction of the first val_unseen episode of each house, houses in file order"


class DemoError(RuntimeError):
    """Something the demo needs is missing or failed; the message says what to do."""


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="run the ROS 2 stack with the shipped model on val_unseen instructions",
                                   description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cache", type=Path, default=None, help="cache folder (world, model)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default CACHE/output)")
    parser.add_argument("--episodes", type=int, default=DEMO_EPISODES, help="val_unseen instructions to run")
    parser.add_argument("--retrain", action="store_true",
                        help="use a demo model trained by DBT into the cache (once) instead of the shipped one")
    parser.add_argument("--train-minutes", type=float, default=8.0,
                        help="with --retrain: time box of the demo model's training loop (first run only)")
    parser.add_argument("--device", default="cpu", help="torch device of the nodes and the training")
    parser.add_argument("--robot", choices=("waypoint", "sim"), default="waypoint",
                        help="waypoint: map_server's simulated robot moves along each edge itself; sim: each "
                             "waypoint becomes a goal_pose that the kinematic robot_sim drives to, arrival by tf")
    parser.add_argument("--speed", type=float, default=SIM_SPEED_MPS,
                        help="with --robot sim: robot_sim's driving speed [m/s]")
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
    cmt_dir, speaker_dir = _choose_model(args, cache, world_dir)

    from crossmap_ros.world.world import World

    world = World.load(world_dir, with_features=False)  # graphs and episodes only: the nodes read the features
    episodes = _pick_episodes(world, args.episodes)
    print(f"[demo] {len(episodes)} instructions: {PICK_RULE}")
    print(f"[demo] nodes starting (logs in {out / 'logs'})", flush=True)
    runs = _run_nodes(world_dir, cmt_dir, speaker_dir, episodes, world, out, args.device, args.robot, args.speed)
    png = _draw(world_dir, world, runs, out / "trajectories.png")
    print(f"\n{_overall(runs)}\n[demo] trajectories over the house plans: {png}")
    print(f"[demo] done in {time.monotonic() - started:.0f} s")
    return 0


def _overall(runs: Sequence[dict[str, Any]]) -> str:
    """One line: successes, SR, mean NE and SPL (success weighted by reference / driven length)."""
    n = len(runs)
    successes = sum(r["success"] for r in runs)
    spl = sum(r["success"] * r["episode"].distance / max(r["episode"].distance, r["length"]) for r in runs) / n
    mean_ne = sum(r["error"] for r in runs) / n
    return (f"[demo] overall: {successes}/{n} reached the goal (SR {successes / n:.2f}, SPL {spl:.2f}, "
            f"mean NE {mean_ne:.2f} m)")


def _choose_model(args: argparse.Namespace, cache: Path, world_dir: Path) -> tuple[Path, Path]:
    """The shipped pair, or (--retrain, or none shipped) the demo's own, trained once into the cache."""
    from crossmap_ros.model.shipped import ShippedModelMissing, default_checkpoint, default_speaker

    if not args.retrain:
        try:
            cmt_dir, speaker_dir = default_checkpoint(), default_speaker()
            print(f"[demo] model: shipped {cmt_dir.parent} (model card: {cmt_dir.parent / 'MODEL.md'})")
            return cmt_dir, speaker_dir
        except ShippedModelMissing as error:
            print(f"[demo] model: {error}\n[demo] model: falling back to --retrain", flush=True)
    return _ensure_model(cache / "model", world_dir, args.train_minutes, args.device)


# -- preparation ---------------------------------------------------------------------------------
def _check_dependencies() -> None:
    needs = [
        ("rclpy", "ROS 2 Jazzy Python (rclpy) is not importable: run `bash scripts/setup.sh`"),
        ("crossmap_interfaces.action", "crossmap_interfaces is not built: run `bash scripts/setup.sh`"),
        ("torch", "PyTorch is missing: run `bash scripts/setup.sh` (installs the CPU wheel)"),
        ("matplotlib", "matplotlib is missing: pip install matplotlib"),
        ("crossmap_ros.model.describe", "the speaker (model/describe.py) is missing from this checkout"),
        ("crossmap_ros.train.dbt.run", "the DBT trainer (train/dbt/run.py) is missing from this checkout"),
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
        return _memory_mapped_features(world_dir)
    from crossmap_ros.world.procedural import DEFAULT_HOUSES, DEFAULT_SEED, generate_world

    print(f"[demo] world: generating the embedded world ({DEFAULT_HOUSES} houses, seed {DEFAULT_SEED}) "
          f"into {world_dir}", flush=True)
    summary = generate_world(world_dir, seed=DEFAULT_SEED, houses=DEFAULT_HOUSES, progress=False)  # atomic
    print(f"[demo] world: done in {summary.seconds:.0f} s")
    return _memory_mapped_features(world_dir)


def _memory_mapped_features(world_dir: Path) -> Path:
    """Store the cached world's panoramas as float32 NPY (the same values), once: two nodes load the
    world at every start, and memory-mapping it is instant where parsing the 160 MB TSV is not."""
    import json

    import numpy as np

    from crossmap_ros.world.features import npy_keys_path, read_tsv, write_npy_keys
    from crossmap_ros.outputs import write_text_atomic
    from crossmap_ros.world.world import feature_file_record

    meta_path = world_dir / "world.json"
    meta = json.loads(meta_path.read_text())
    if not meta["features"].endswith(".tsv"):
        return world_dir
    tsv = world_dir / meta["features"]
    store = read_tsv(tsv)
    npy = tsv.with_suffix(".npy")
    np.save(npy, np.stack([row for _, row in store.items()]).astype(np.float32))
    write_npy_keys(npy_keys_path(npy), store.keys())
    meta.update({"features": str(npy.relative_to(world_dir)), **feature_file_record(npy, len(store))})
    write_text_atomic(meta_path, json.dumps(meta, indent=1))  # the world switches files only now
    tsv.unlink()
    return world_dir


def demo_dbt_config() -> Any:
    """A DBT run sized for ~10 minutes on 2 CPU cores (small CMT and CMS, few updates)."""
    from crossmap_ros.train.dbt.config import dbt_preset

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
    from crossmap_ros.train.dbt.run import DBTRun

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
    """`count` val_unseen episodes by PICK_RULE (fixed, so runs compare)."""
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
               out: Path, device: str, robot: str = "waypoint", speed: float = SIM_SPEED_MPS) -> list[dict[str, Any]]:
    from crossmap_ros.nodes.client import CrossMapClient, ServerUnavailable
    from crossmap_ros.nodes.launching import NodeProcess, robot_nodes

    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    config = Path(__file__).resolve().parents[2] / "config" / "crossmap.yaml"
    params_file = config if config.is_file() else None
    first = episodes[0]
    common = {"world": str(world_dir), "checkpoint": str(cmt_dir), "device": device}
    extra = {
        "map_server": {"scan": first.scan, "start_node": first.path[0]},
        "graph_localizer": {"scan": first.scan, "start_node": first.path[0]},
        "robot_sim": {"speed_mps": speed},
        "speaker": {"speaker_checkpoint": str(speaker_dir)},
    }
    specs = {name: {**common, **mode, **extra.get(name, {})} for name, mode in robot_nodes(robot)}
    print(f"[demo] robot: {robot} ({', '.join(specs)})", flush=True)
    processes = [NodeProcess(name, params, params_file, log_path=logs / f"{name}.log")
                 for name, params in specs.items()]
    try:
        with CrossMapClient("crossmap_demo") as client:
            try:
                tic = time.monotonic()
                _wait_ready(client, processes, ServerUnavailable)
                print(f"[demo] nodes ready in {time.monotonic() - tic:.0f} s", flush=True)
                print(f"[demo] navigator: {_policy_line(logs / 'navigator.log')}", flush=True)
            except ServerUnavailable as error:
                raise DemoError(f"{error}\n{_dead_nodes(processes)}") from None
            return [_run_episode(client, world, episode, i + 1) for i, episode in enumerate(episodes)]
    finally:
        for process in processes:
            process.stop()


def _policy_line(log: Path) -> str:
    """What the navigator said it runs (precision, runtime and why), from its startup line."""
    text = log.read_text(errors="replace") if log.is_file() else ""
    for line in text.splitlines():
        if "policy from " in line and "precision " in line:
            return line[line.index("precision "):]
    return f"(no policy line in {log})"


def _wait_ready(client: Any, processes: Sequence[Any], unavailable: type[Exception], timeout_s: float = 180) -> None:
    """Wait for the nodes' services, giving up at once when a node process has exited."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            client.wait_until_ready(timeout_s=5)
            return
        except unavailable:
            if time.monotonic() > deadline or not all(process.running for process in processes):
                raise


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
    success = error < SUCCESS_DISTANCE
    print(f"  outcome: {'SUCCESS' if success else 'failure'} | NE {error:.2f} m | "
          f"{len(path) - 1} moves, {result.path_length:.1f} m | ended: {result.message}")
    if result.final_pose.header.frame_id:
        p = result.final_pose.pose.position
        print(f"  robot  : stopped at ({p.x:.2f}, {p.y:.2f}) in {result.final_pose.header.frame_id}, "
              f"{result.distance_to_stop_node:.2f} m from {result.stop_node_id[:8]}, drove "
              f"{result.distance_driven:.1f} m (pose from {result.pose_source})")
    if result.unknown_words:
        print(f"  not understood (rephrase): {', '.join(result.unknown_words)}")
    description = client.describe_path([])
    said = description.instruction if description.success else f"(speaker failed: {description.message})"
    print(f"  human  : {instruction}\n  speaker: {said}")
    return {"episode": episode, "path": path, "success": success, "error": error, "described": said,
            "length": float(result.path_length)}


def _draw(world_dir: Path, world: Any, runs: Sequence[dict[str, Any]], png: Path) -> Path:
    """One panel per episode and floor it touches: the house plan (rooms with names, walls, doors,
    objects), the graph, the reference path (green), the driven path (red), start, goal and the
    3 m success radius."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = []
    for number, run_info in enumerate(runs, start=1):
        episode = run_info["episode"]
        record = json.loads((world_dir / "houses" / f"{episode.scan}.json").read_text())
        floor_of = {v["image_id"]: v["floor"] for v in record["viewpoints"]}
        floors = sorted({floor_of[vp] for vp in (*episode.path, *run_info["path"])})
        panels += [(number, run_info, record, floor_of, f) for f in floors]
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 6.0 * rows), squeeze=False)
    for ax in axes.flat[len(panels):]:
        ax.set_axis_off()
    for ax, (number, run_info, record, floor_of, f) in zip(axes.flat, panels):
        _draw_panel(ax, plt, world.graphs[run_info["episode"].scan], record, floor_of, f, run_info, number)
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)
    return png


def _draw_panel(ax: Any, plt: Any, graph: Any, record: dict, floor_of: dict[str, int], f: int,
                run_info: dict[str, Any], number: int) -> None:
    """One floor of one episode: plan, graph edges, both paths (segments touching this floor)."""
    from crossmap_ros.world.procedural.drawing import draw_edges, draw_floor

    draw_floor(ax, record, f)
    draw_edges(ax, graph, floor_of, f, color="#9a9a9a", width=0.5)
    episode = run_info["episode"]
    styles = ((episode.path, "#2ca02c", "-", 5.0, "reference"), (run_info["path"], "#d62728", "--", 2.2, "driven"))
    for path, color, style, width, label in styles:  # the wide reference stays visible under the driven path
        for k, (a, b) in enumerate(zip(path[:-1], path[1:])):
            if f in (floor_of[a], floor_of[b]):
                pa, pb = graph.position(a), graph.position(b)
                ax.plot([pa[0], pb[0]], [pa[1], pb[1]], color=color, ls=style, lw=width, alpha=0.9, zorder=5,
                        solid_capstyle="round", label=label if k == 0 else None)
    start, goal = episode.path[0], episode.path[-1]
    if floor_of[start] == f:
        ax.scatter(*graph.position(start)[:2], s=90, color="black", zorder=6, label="start")
    if floor_of[goal] == f:
        gx, gy = graph.position(goal)[:2]
        ax.add_patch(plt.Circle((gx, gy), SUCCESS_DISTANCE, color="#2ca02c", alpha=0.15, zorder=4,
                                label=f"goal radius {SUCCESS_DISTANCE:.0f} m"))
        ax.scatter([gx], [gy], s=160, marker="*", color="#2ca02c", edgecolor="black", zorder=6, label="goal")
    verdict = "SUCCESS" if run_info["success"] else "failure"
    ax.set_title(f"{number}. {episode.scan[:10]} path {episode.path_id}, floor {f}: {verdict}, "
                 f"NE {run_info['error']:.1f} m", fontsize=10)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=5, fontsize=7, frameon=False)
