"""Benchmark of the ROS 2 nodes (not a test): waypoint latency of map_server + navigator processes.

Two latencies, p50/p95 over at least `--steps` samples each:
  instruction -> first waypoint: from publishing on /nav_instruction to the navigator's first
      /next_waypoint (its header stamp): DDS both ways, tokenising + encoding the instruction,
      the edges service call and one CMT step;
  panorama -> next waypoint: from the map server's panorama stamp (published on arrival) to the
      stamp of the waypoint the navigator sends from that node: panorama transport, edges service
      call, one cached CMT step, waypoint publication.
The robot drives instantly (speed_mps 0), so the figures are the stack's own overhead. Stamps
and the local clock are the same system clock (one machine). Prints the config and machine.

    .venv/bin/python bench/bench_nodes.py [--world DIR] [--checkpoint DIR] [--steps 100]

Defaults: the demo's cache (artifacts/demo: world and trained CMT) when present; otherwise a
small generated world and an untrained small CMT (random weights: it may stop early, which only
costs more instructions).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "artifacts" / "demo"


def _stamp_s(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _percentiles(samples: list[float]) -> str:
    ms = sorted(1000.0 * s for s in samples)
    p95 = ms[min(len(ms) - 1, int(round(0.95 * (len(ms) - 1))))]
    return f"p50 {statistics.median(ms):7.2f} ms   p95 {p95:7.2f} ms   (n={len(ms)}, max {ms[-1]:.1f} ms)"


def _machine() -> str:
    import torch

    from crossmap_ros.model.hardware import bf16_units, cpu_model_and_flags

    cpu = cpu_model_and_flags()[0] or "?"
    units = ", ".join(bf16_units()) or "no bf16 units"
    return (f"{platform.node()} | {cpu} ({units}) | {os.cpu_count()} cores | Python {platform.python_version()} | "
            f"torch {torch.__version__} | RMW {os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)')}")


def _prepare(args: argparse.Namespace, scratch: Path) -> tuple[Path, Path, str]:
    """World and checkpoint to benchmark, and a line saying where they came from."""
    world = args.world or (DEMO / "world" if (DEMO / "world" / "world.json").is_file() else None)
    if world is None:
        from crossmap_ros.world.procedural import generate_world

        world = scratch / "world"
        generate_world(world, seed=1, houses=4, progress=False)
    checkpoint = args.checkpoint
    origin = f"checkpoint {checkpoint}"
    if checkpoint is None:
        for candidate in (DEMO / "model" / "cmt", DEMO / "model" / "last" / "cmt"):
            if (candidate / "config.json").is_file() and args.world is None:
                checkpoint, origin = candidate, f"demo checkpoint {candidate}"
                break
    if checkpoint is None:
        import torch

        from crossmap_ros.model.checkpoint import save_checkpoint
        from crossmap_ros.model.cmt import CrossMapTransformer
        from crossmap_ros.model.config import CMTConfig
        from crossmap_ros.world.world import World

        torch.manual_seed(0)
        config = CMTConfig.small(World.load(world).feature_dim)
        checkpoint = save_checkpoint(scratch / "cmt", CrossMapTransformer(config))
        origin = "untrained small CMT (random weights)"
    return Path(world), Path(checkpoint), origin


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--world", type=Path, default=None)
    parser.add_argument("--checkpoint", type=Path, default=None)
    parser.add_argument("--steps", type=int, default=100, help="minimum samples of each latency")
    parser.add_argument("--max-steps", type=int, default=10, help="navigator step limit per instruction")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(50 + os.getpid() % 50))

    from crossmap_ros.model.checkpoint import read_config
    from crossmap_ros.nodes.client import CrossMapClient
    from crossmap_ros.nodes.common import ros_yaw
    from crossmap_ros.nodes.launching import NodeProcess
    from crossmap_ros.world.world import World

    with tempfile.TemporaryDirectory(prefix="bench_nodes_") as tmp:
        scratch = Path(tmp)
        world_dir, checkpoint, origin = _prepare(args, scratch)
        world = World.load(world_dir)
        episodes = [ep for ep in world.split("val_unseen") if ep.instructions]
        _kind, model_config, _meta = read_config(checkpoint)
        print(f"machine : {_machine()}")
        print(f"world   : {world_dir} ({len(world.graphs)} scans, F={world.feature_dim})")
        print(f"model   : {origin}; hidden {model_config.hidden}, heads {model_config.heads}, "
              f"layers {model_config.layers}, view_dim {model_config.view_dim}; device {args.device}, "
              f"1 torch thread; navigator max_steps {args.max_steps}; nodes as separate processes")
        first = episodes[0]
        common = {"world": str(world_dir), "checkpoint": str(checkpoint), "device": args.device}
        processes = [
            NodeProcess("map_server", {**common, "scan": first.scan, "start_node": first.path[0]},
                        log_path=scratch / "map_server.log"),
            NodeProcess("navigator", {**common, "max_steps": args.max_steps, "torch_threads": 1},
                        log_path=scratch / "navigator.log"),
        ]
        instruction_latency: list[float] = []
        step_latency: list[float] = []
        runs = 0
        try:
            with CrossMapClient("bench_nodes") as client:
                client.wait_until_ready(timeout_s=180, speaker=False)
                while len(instruction_latency) < args.steps or len(step_latency) < args.steps:
                    episode = episodes[runs % len(episodes)]
                    runs += 1
                    if not client.reset_robot(episode.path[0], episode.scan, ros_yaw(episode.heading)).success:
                        raise RuntimeError(f"reset failed for {episode.scan}/{episode.path[0]}")
                    client.wait_for(lambda ep=episode: client.panoramas and client.panoramas[-1].node_id == ep.path[0])
                    n_paths, n_wp, n_pano = len(client.paths), len(client.waypoints), len(client.panoramas)
                    sent = time.time()
                    client.publish_instruction(episode.instructions[0])
                    if not client.wait_for(lambda n=n_paths: len(client.paths) > n, timeout_s=60):
                        raise RuntimeError("a run did not end within 60 s; see the navigator log")
                    waypoints = client.waypoints[n_wp:]
                    panoramas = client.panoramas[n_pano - 1:]  # the start panorama, then each arrival
                    if waypoints:
                        instruction_latency.append(_stamp_s(waypoints[0].header.stamp) - sent)
                    for prev_pano, waypoint in zip(panoramas[1:], waypoints[1:]):
                        step_latency.append(_stamp_s(waypoint.header.stamp) - _stamp_s(prev_pano.header.stamp))
                    if runs > 50 * args.steps:
                        raise RuntimeError("the policy almost never moves: too few samples")
        finally:
            for process in processes:
                process.stop()
            if any(p.process.returncode not in (0, None) for p in processes):
                print(processes[1].log_text()[-2000:], file=sys.stderr)
        print(f"runs    : {runs} instructions")
        print(f"instruction -> first waypoint : {_percentiles(instruction_latency)}")
        print(f"panorama    -> next waypoint  : {_percentiles(step_latency)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
