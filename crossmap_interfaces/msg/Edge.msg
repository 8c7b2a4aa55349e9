# One traversable edge of the topological map, seen from its source node.
# Angles follow the R2R simulator: heading is measured clockwise from the map's +y axis
# (radians, in [0, 2*pi)), elevation is positive upwards (radians), both in the map frame.

string source_id                   # node the edge leaves from
string target_id                   # node the edge leads to
float64 heading                    # [rad] absolute heading from source to target, map frame
float64 elevation                  # [rad] elevation from source to target (stairs up > 0)
float64 distance                   # [m] 3-D euclidean length of the edge
geometry_msgs/Point target_position  # [m] target position in the map frame (z up)
