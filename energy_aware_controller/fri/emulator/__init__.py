"""The FRI robot emulator: a KUKA controller on the FRI wire, backed by a MuJoCo iiwa 7 (ROS-free).

* :mod:`.robot` — :class:`~.robot.FriRobotEmulator`, its state, control and thread (the overview);
* :mod:`.config` — :class:`~.config.EmulatorConfig`, what a Sunrise application would configure;
* :mod:`.status` — the session state and counters it reports;
* :mod:`.send_loop` — its cycle on a grid of send slots; :mod:`.pacing` — how well it keeps them;
* :mod:`.session` — the session state machine and the connection quality;
* :mod:`.command_reception` — the client's commands: impairments, deadline, header and safety checks;
* :mod:`.command_application` — the newest command applied to the plant per client command mode;
* :mod:`.monitoring` — the monitoring message, encoded and sent;
* :mod:`.process` — the emulator in a process of its own, as the ``fri_robot`` node runs it.
"""
