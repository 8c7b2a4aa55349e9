# A waypoint command: the next node to drive to along an edge from the current node.

std_msgs/Header header             # frame_id is the map frame
string node_id                     # target node; must be adjacent to the robot's node
geometry_msgs/Point position       # [m] target position in the map frame, when known
string goal_id                     # UUID (8-4-4-4-12 hex) of the run this waypoint belongs to (may be empty)
float64 yaw                        # [rad] REP 103 direction of the edge being driven (map frame): the
                                   # heading the robot should have on arrival; 0 when not given
