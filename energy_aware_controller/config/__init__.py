"""The parameter schemas, ROS-free: the controller's (read from ROS 2 parameter files), every
node's (``node_parameters``), and the one declaration type they share."""
