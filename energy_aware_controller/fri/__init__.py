"""KUKA FRI (Fast Robot Interface) without ROS: wire schema, client core, robot emulator.

* :mod:`.schema` — FRI 1.15 and 2.7 proto2 message classes built from tables (docs/fri_protocol.md);
* :mod:`.wire` — encode/decode with the required-field, identifier and 7-value checks;
* :mod:`.client.commands` — what the client sends in each session state;
* :mod:`.client.torque_guard` — validate, clip and rate-limit every torque before it is sent;
* :mod:`.client.velocity_filter` — the joint velocity estimate (FRI sends none);
* :mod:`.gravity` — g(q) for the loops and the gravity-configuration rule;
* :mod:`.client.fri_client` — the UDP client core the ``fri_bridge`` node wraps (its socket loop
  :mod:`.client.client_socket_loop`, its configuration :mod:`.client.client_config`, its
  status :mod:`.client.client_status`, the sample it hands out :mod:`.client.robot_sample`);
* :mod:`.emulator` — a MuJoCo-backed KUKA controller for tests (``fri_robot``).
"""
