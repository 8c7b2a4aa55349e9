"""Reliability benchmark of the ROS 2 nodes (not a test): soak, request bursts, SIGTERM trials.

  soak        : `--episodes` goals (reset the robot to an episode's start, follow its instruction)
                against one map_server + navigator; the navigator's RSS is sampled every 100
                episodes and its least-squares slope reported in MiB per 100 episodes (target:
                at most 0.1 over 2000 episodes, the issue-16 bar). The first `--warmup` episodes
                (default 500) are not in the slope: they fill what is bounded by design, the
                action server's results of the last 60 s of goals and the navigator's panoramas
                of 64 nodes.
  bursts      : `--describe-calls` (200) concurrent /describe_path calls and `--goals` (150)
                concurrent goals from one client with the stack's QoS; every call must be answered
                (described, or "overloaded ..." past the speaker's queue) and every goal rejected
                (past the navigator's bound) or accepted and ended (the newest runs, the others end
                PREEMPTED). Then `--default-qos` (20) goals and calls from clients with rclpy's
                default QoS (depth 10), which may lose on their own side what exceeds their depth.
  hostile     : the invisible instructions of issue 30 (nonspacing marks, invisible letters) as
                goals and topic messages while a goal runs: all refused, the run not pre-empted;
                `--spoofed` (80) panoramas of made-up nodes while idle, then a goal must not end ERROR.
  SIGTERM     : `--trials` times: a fresh navigator, a goal whose run lasts seconds, SIGTERM after a
                random delay; the exit code and time (target 0, under 2 s) and whether the goal's
                result reached the client.

    .venv/bin/python bench/bench_reliability.py [--episodes 2000] [--trials 20] [--world DIR] [--checkpoint DIR]

World and checkpoint as bench/bench_nodes.py chooses them (demo cache, else a small generated
world and an untrained small CMT); an untrained tiny speaker is added when the checkpoint has none.
Every process is localhost-only with the loopback Fast DDS profile and its own ROS_DOMAIN_ID.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_nodes import _machine, _prepare
from reliability_probes import (
    INVISIBLE,
    default_qos_bursts,
    describe_burst,
    goal_burst,
    invisible_instructions,
    spoofed_panorama_flood,
    wait_all,
)

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "crossmap_ros" / "config" / "fastdds_localhost.xml"
SAMPLE_EVERY = 100


def _rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for pid {pid}")


def _slope(xs: list[float], ys: list[float]) -> float:
    """Least-squares slope of ys over xs (0 with fewer than two points)."""
    if len(xs) < 2:
        return 0.0
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    var = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / var if var else 0.0


def _soak(client, navigator, episodes: list, count: int, max_steps: int, warmup: int) -> dict:
    from crossmap_ros.nodes.common import ros_yaw

    reasons: dict[int, int] = {}
    failures, samples = 0, []
    start = time.monotonic()
    for i in range(count):
        episode = episodes[i % len(episodes)]
        if not client.reset_robot(episode.path[0], episode.scan, ros_yaw(episode.heading)).success:
            failures += 1
            continue
        try:
            result = client.follow(episode.instructions[0], max_steps=max_steps, timeout_s=60)
        except TimeoutError:
            result = None
        if result is None:
            failures += 1
        else:
            reasons[result.reason] = reasons.get(result.reason, 0) + 1
        if (i + 1) % SAMPLE_EVERY == 0:
            samples.append((i + 1, _rss_mib(navigator.process.pid)))
    elapsed = time.monotonic() - start
    measured = [(n, rss) for n, rss in samples if n >= warmup]
    slope = _slope([n / 100.0 for n, _ in measured], [rss for _, rss in measured])
    return {"episodes": count, "failures": failures, "reasons": reasons, "samples": samples,
            "slope": slope, "seconds": elapsed}


def _sigterm_trials(client, common: dict, trials: int, scratch: Path, rng: random.Random) -> dict:
    from crossmap_ros.nodes.launching import NodeProcess

    exits, answered, codes = [], 0, []
    for trial in range(trials):
        navigator = NodeProcess("navigator", {**common, "max_steps": 12}, log_path=scratch / f"sigterm-{trial}.log")
        client.wait_until_ready(timeout_s=180, speaker=False)
        handle = client.send_goal("keep walking through the house")
        result = handle.get_result_async() if handle.accepted else None
        time.sleep(rng.uniform(0.0, 2.0))
        start = time.monotonic()
        os.killpg(navigator.process.pid, signal.SIGTERM)
        try:
            codes.append(navigator.process.wait(timeout=10))
        except subprocess.TimeoutExpired:
            codes.append(None)
        exits.append(time.monotonic() - start)
        navigator.stop()
        if result is not None and wait_all([result], 3.0):
            answered += 1
    return {"trials": trials, "clean": sum(c == 0 for c in codes), "max_exit": max(exits, default=0.0),
            "under_2s": sum(e < 2.0 for e in exits), "answered": answered}


def _speaker_for(checkpoint: Path, scratch: Path) -> tuple[Path, str]:
    """The checkpoint's speaker/, or an untrained tiny speaker beside a copy of the CMT."""
    if (checkpoint / "speaker" / "config.json").is_file():
        return checkpoint, "its speaker/"
    import shutil

    from crossmap_ros.model.checkpoint import load_model, save_checkpoint
    from crossmap_ros.model.speaker import CrossMapSpeaker
    from crossmap_ros.train.speaker.training import speaker_config

    copy = scratch / "cmt_with_speaker"
    shutil.copytree(checkpoint, copy)
    cmt = load_model(copy)
    config = speaker_config("tiny", action_dim=cmt.config.hidden, max_actions=cmt.config.max_actions)
    save_checkpoint(copy / "speaker", CrossMapSpeaker(config))
    return copy, "untrained tiny speaker"


def _burst_rows(who: str, described: dict, goals: dict) -> list[tuple[str, str, str]]:
    """Table rows of one describe burst and one goal burst."""
    calls, n = described["calls"], goals["goals"]
    return [
        (f"{who}{calls} describe calls: answered (ok / overloaded / other)",
         f"{described['answered']} ({described['ok']} / {described['overloaded']} / {described['other']})",
         f"{calls} (other 0)"),
        (f"{who}{n} goals: responded / accepted / rejected", f"{goals['responded']} / {goals['accepted']} / "
                                                             f"{goals['rejected']}", f"{n} responded"),
        (f"{who}{n} goals: results of accepted (pre-empted)", f"{goals['results']} ({goals['preempted']})",
         "one per accepted"),
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--world", type=Path, default=None)
    parser.add_argument("--checkpoint", type=Path, default=None)
    parser.add_argument("--episodes", type=int, default=2000, help="soak length (shorten for a quick look)")
    parser.add_argument("--trials", type=int, default=20, help="SIGTERM trials")
    parser.add_argument("--warmup", type=int, default=500, help="soak episodes left out of the RSS slope")
    parser.add_argument("--max-steps", type=int, default=5, help="navigator step limit per soak episode")
    parser.add_argument("--runtime", default="auto", choices=("auto", "torch", "onnx"),
                        help="the soaked navigator's step runtime (its `runtime` parameter)")
    parser.add_argument("--seed", type=int, default=16)
    parser.add_argument("--describe-calls", type=int, default=200, help="concurrent describe calls of the burst")
    parser.add_argument("--goals", type=int, default=150, help="concurrent goals of the burst")
    parser.add_argument("--default-qos", type=int, default=20, help="goals and calls from default-QoS clients")
    parser.add_argument("--spoofed", type=int, default=80, help="panoramas of made-up nodes in the flood")
    args = parser.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    os.environ.setdefault("ROS_DOMAIN_ID", str(102 + os.getpid() % 50))  # apart from the tests' 1..101

    from crossmap_ros.nodes.client import CrossMapClient
    from crossmap_ros.nodes.launching import NodeProcess
    from crossmap_ros.world.world import World

    with tempfile.TemporaryDirectory(prefix="bench_reliability_") as tmp:
        scratch = Path(tmp)
        world_dir, checkpoint, origin = _prepare(argparse.Namespace(world=args.world, checkpoint=args.checkpoint), scratch)
        checkpoint, speaker_origin = _speaker_for(checkpoint, scratch)
        world = World.load(world_dir)
        episodes = [ep for ep in world.split("val_unseen") if ep.instructions]
        first = episodes[0]
        common = {"world": str(world_dir), "checkpoint": str(checkpoint), "torch_threads": 1}
        print(f"machine : {_machine()}")
        print(f"world   : {world_dir} ({len(world.graphs)} scans, F={world.feature_dim}, "
              f"{len(episodes)} val_unseen episodes)")
        print(f"model   : {origin}; speaker: {speaker_origin}; cpu, 1 torch thread; nodes as separate processes")
        print(f"config  : soak {args.episodes} episodes (max_steps {args.max_steps}), RSS every {SAMPLE_EVERY}, "
              f"slope from episode {args.warmup}; navigator runtime {args.runtime}; SIGTERM trials {args.trials}; "
              f"ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}")
        processes = [
            NodeProcess("map_server", {**common, "scan": first.scan, "start_node": first.path[0]},
                        log_path=scratch / "map_server.log"),
            NodeProcess("navigator", {**common, "max_steps": args.max_steps, "runtime": args.runtime},
                        log_path=scratch / "navigator.log"),
            NodeProcess("speaker", {**common, "beam_size": 1}, log_path=scratch / "speaker.log"),
        ]
        try:
            with CrossMapClient("bench_reliability") as client:
                client.wait_until_ready(timeout_s=300)
                soak = _soak(client, processes[1], episodes, args.episodes, args.max_steps, args.warmup)
                path = list(first.path[:3])
                described = describe_burst(client._describe, path, args.describe_calls)
                goals = goal_burst(client._follow, args.goals)
                default = default_qos_bursts(client, args.default_qos, args.default_qos, path)
                if not client.reset_robot(first.path[0], first.scan).success:
                    raise RuntimeError(f"map server refused a reset to {first.scan}/{first.path[0]}")
                invisible = invisible_instructions(client, max_steps=12)
                spoofed = spoofed_panorama_flood(client, args.spoofed, world.feature_dim, args.max_steps)
                processes[1].stop()
                trials = _sigterm_trials(client, common, args.trials, scratch, random.Random(args.seed))
        finally:
            for process in processes:
                process.stop()
    samples = ", ".join(f"{n}:{rss:.1f}" for n, rss in soak["samples"])
    rows = [
        ("soak episodes (failed)", f"{soak['episodes']} ({soak['failures']})", "0 failed"),
        ("soak outcomes by reason", str(dict(sorted(soak["reasons"].items()))), "-"),
        ("soak time", f"{soak['seconds']:.0f} s ({soak['episodes'] / soak['seconds']:.1f} episodes/s)", "-"),
        ("navigator RSS [MiB] at episode", samples or "-", "-"),
        ("navigator RSS slope", f"{soak['slope']:+.3f} MiB / 100 episodes", "<= 0.1"),
        *_burst_rows("", described, goals),
        *_burst_rows("default-QoS ", default["describe"], default["goals"]),
        (f"{len(INVISIBLE)} invisible instructions: goals rejected", str(invisible["rejected"]), str(len(INVISIBLE))),
        ("  the running goal pre-empted by them", str(invisible["running_preempted"]), "False"),
        (f"{spoofed['panoramas']} spoofed panoramas, then a goal", f"{'ok' if spoofed['ok'] else 'FAILED'}: "
                                                                   f"{spoofed['reason']}", "not ERROR"),
        ("SIGTERM trials: exit 0", f"{trials['clean']} / {trials['trials']}", "all"),
        ("SIGTERM trials: exit under 2 s (max)", f"{trials['under_2s']} / {trials['trials']} "
                                                 f"({trials['max_exit']:.2f} s)", "all"),
        ("SIGTERM trials: result reached the client", f"{trials['answered']} / {trials['trials']}", "all"),
    ]
    width = max(len(name) for name, _, _ in rows)
    print(f"\n{'measure':<{width}}  value  [target]")
    for name, value, target in rows:
        print(f"{name:<{width}}  {value}  [{target}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
