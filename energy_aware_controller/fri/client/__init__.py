"""The FRI client side, ROS-free: the client core (a session with the robot), its process
and channel, the command guards and filters."""
