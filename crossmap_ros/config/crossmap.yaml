# Parameters of the three nodes (rclpy reads this with `--ros-args --params-file`).
# `world` and `checkpoint` have no sensible default: pass them with `-p world:=DIR -p checkpoint:=DIR`
# (command-line values override this file) or edit them here.
/**:
  ros__parameters:
    world: ""                  # world directory: world.json, connectivity/, features/, r2r/
    checkpoint: ""             # CMT checkpoint directory (config.json + model.safetensors)
    device: cpu                # torch device: cpu, cuda, cuda:1
    torch_threads: 1           # CPU threads per node for torch (0: torch's default)

map_server:
  ros__parameters:
    scan: ""                   # house to start in; empty: the world's first
    start_node: ""             # empty: the scan's first node
    start_heading: 0.0         # [rad] clockwise from +y
    speed_mps: 0.0             # simulated driving speed; 0 arrives instantly
    panorama_topic: /panorama
    waypoint_topic: /next_waypoint

navigator:
  ros__parameters:
    max_steps: 15              # step limit when a goal asks for 0
    service_timeout_s: 3.0     # wait for the map server's edges service and its answer
    arrival_timeout_s: 10.0    # wait for the panorama of a waypoint's node
    edges_service: /map_server/get_adjacent_edges
    panorama_topic: /panorama
    waypoint_topic: /next_waypoint
    instruction_topic: /nav_instruction
    diagnostics_period_s: 1.0

speaker:
  ros__parameters:
    speaker_checkpoint: ""     # CMS checkpoint; empty: <checkpoint>/speaker
    beam_size: 3               # 1: greedy decoding
    path_topic: /navigator/path
    service_name: /describe_path
