# The path the navigator drove for one instruction, published latched when the run ends (the
# speaker describes it when asked for "the last path").

std_msgs/Header header             # stamp of the end of the run; frame_id is the map frame
string goal_id                     # instruction/goal the run served
string instruction                 # the instruction as received
string[] path                      # visited node ids, start first
float64 start_yaw                  # [rad] robot yaw at the first node, map frame (REP 103)
uint8 reason                       # FollowInstruction.Result REASON_* code
bool success                       # FollowInstruction.Result.success: STOP, and the robot within the success radius
