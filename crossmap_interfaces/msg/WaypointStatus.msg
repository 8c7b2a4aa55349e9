# What became of a waypoint handed to the robot's navigation (published by waypoint_bridge).
# The navigator ends the run with the message when a waypoint of its goal FAILED, instead of
# waiting out its arrival timeout.

uint8 SENT = 0                     # the pose went to the robot's navigation
uint8 ARRIVED = 1                  # the robot is within the bridge's tolerance of the pose
uint8 FAILED = 2                   # timeout, goal rejected or aborted, server missing; see message

std_msgs/Header header             # stamp of the event; frame_id is the global frame of the pose
string goal_id                     # the Waypoint's goal_id (the navigator's run)
string node_id                     # the Waypoint's node_id
uint8 status                       # one of the constants above
string message                     # why it FAILED (empty otherwise)
geometry_msgs/PoseStamped pose     # the pose sent for the waypoint
