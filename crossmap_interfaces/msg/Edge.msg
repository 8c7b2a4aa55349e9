# One traversable edge of the topological map, seen from its source node.
# Angles follow REP 103 in the map frame: yaw is counter-clockwise from the map's +x axis
# (radians, in (-pi, pi]); elevation is the angle above the horizontal plane (radians, up > 0).

string source_id                   # node the edge leaves from
string target_id                   # node the edge leads to
float64 yaw                        # [rad] absolute direction from source to target, map frame
float64 elevation                  # [rad] elevation from source to target (stairs up > 0)
float64 distance                   # [m] 3-D euclidean length of the edge
geometry_msgs/Point target_position  # [m] target position in the map frame (z up)
