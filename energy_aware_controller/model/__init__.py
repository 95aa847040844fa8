"""The robot model, ROS-free: the URDF's kinematics and dynamics (pinocchio, and the compiled
chain dynamics), forward kinematics, one tick's robot state, rotations and poses."""
