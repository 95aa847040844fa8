"""The controller node's policies, ROS-free: which joints a state carries, a goal's checks,
the per-state bookkeeping and watchdog, what /diagnostics and ~/constraints report."""
