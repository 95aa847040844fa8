"""ROS 2 messages on the wire: CDR bytes and ``ros2msg`` definitions (:mod:`.cdr`), and the
nodes' hand-written per-tick messages on the same rules (:mod:`.per_tick_messages`).

Importing them needs no ROS; the writers' self-checks import rclpy's message types.
"""
