# Parameters of topo_map_server, navigator, speaker, waypoint_bridge and robot_sim, for `--params-file`
# (and the launch file).
#
# Every default lives in the node's declaration (`ros2 param describe <node> <name>` shows it with
# its range, and whether it is read-only); this file holds only what a deployment changes, in the
# `/**` section, so a later `-p name:=value` on the command line still overrides it (a test fails
# when this file repeats a declared default). Examples:
#   world: /path/to/world        checkpoint: /path/to/cmt      device: cuda
#   speed_mps: 0.5               max_steps: 20                 beam_size: 1
/**:
  ros__parameters: {}
