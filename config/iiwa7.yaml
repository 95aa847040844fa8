# Controller defaults for the KUKA LBR iiwa 7 R800: the paper's Table I.
# ROS 2 parameter file: `ros2 run energy_aware_controller controller --ros-args
# --params-file config/iiwa7.yaml`; the ROS-free core reads the same file
# (EnergyAwareController.from_yaml). Nested keys are dotted parameter names.
/**/controller:
  ros__parameters:
    robot_description_file: ""        # empty = packaged urdf/iiwa7.urdf
    base_frame: link_0
    ee_frame: link_ee                 # the flange, frame 7 of the paper
    joint_names: [A1, A2, A3, A4, A5, A6, A7]
    stiffness:
      translational_n_per_m: [2000.0]   # K_t = 2000 I3
      rotational_nm_per_rad: [100.0]    # K_r = 100 I3
      coupling_n_per_rad: [0.0]         # K_c = 0
    energy_limit_j: 2.0               # E_max (ISO/TS 15066 range 0.52-2.5 J)
    power_limit_w: 0.5                # P_max
    damping_nms_per_rad: [5.0]        # B_init = 5 I7
    compensate_gravity: true
    compensate_coriolis: true
    torque_rate_limit_nm_per_s: 1000.0
    stiffness_ramp_s: 0.5
    # the sampled loop (control/loop_stability.py): every feedback gain is capped so the loop is
    # stable for this delay and period; set loop_delay_ticks 0 for the sim's lockstep, 1 for
    # FRI, 2 for the real-time sim (sim.launch.xml does), loop_period_s to FRI's send period
    loop_delay_ticks: 1
    loop_period_s: 0.001
    stability_caps: true              # false = the paper's gains
    stability_gain_margin: 2.0
    # reflected rotor inertia the caps rely on: the lightest the joints can be (the sim's
    # default plant has 0.01; docs/plant_model.md)
    rotor_inertia_kgm2: [0.001]
    velocity_limits:                  # extension, off: damping beyond a fraction of the data-sheet
      fraction: 0.0                   # velocities (0.8 tried: excites the wrist over FRI's delay)
      gain_nms_per_rad: 30.0
    wall_approach:                    # extension: brake a point towards a wall beyond the speed
      deceleration_m_per_s2: 0.1      # this deceleration still stops before the wall (0 = off)
      time_constant_s: 0.02
    motion_torque_rise_nm_per_s: 10.0 # extension: the spring torque rises this fast (0 = at once)
    joint_limits:
      enabled: true
      activation_distance_rad: [0.2]  # q_J
      gain: 0.025                     # Omega
      damping_ratio: 0.7              # extension: damping inside the zones (0 = the paper)
      saturation_distance_rad: 0.02
    points:
      names: [link_2, link_3, link_4, link_5, link_6, link_7, flange]
      link_2: {link: link_2}
      link_3: {link: link_3}
      link_4: {link: link_4}
      link_5: {link: link_5}
      link_6: {link: link_6}
      link_7: {link: link_7}
      flange: {link: link_ee}
    walls:
      names: [C1, C2, C3]
      C1:                             # x = 0.5 plane, robot stays at x < 0.5
        corners_m: [0.5, 1.0, 0.0,  0.5, 1.0, 0.9,  0.5, -1.0, 0.0,  0.5, -1.0, 0.9]
        allowed_direction: [-1.0, 0.0, 0.0]
        points: [link_2, link_3, link_4, link_5, link_6, link_7, flange]
        activation_distance_m: 0.05
        gamma: 2.0
        repulsive_stiffness_n_per_m: [10.0]
        damping_ratio: 0.7            # extension: damping along the push (0 = the paper)
      C2:                             # z = 0.9 plane, robot stays below
        # Table I prints the second corner as (0.5, 1, 0.9) again: a typo for (0.5, -1, 0.9)
        corners_m: [0.5, 1.0, 0.9,  0.5, -1.0, 0.9,  -1.0, -1.0, 0.9,  -1.0, 1.0, 0.9]
        allowed_direction: [0.0, 0.0, -1.0]
        points: [link_2, link_3, link_4, link_5, link_6, link_7, flange]
        activation_distance_m: 0.05
        gamma: 2.0
        repulsive_stiffness_n_per_m: [10.0]
        damping_ratio: 0.7            # extension: damping along the push (0 = the paper)
      C3:                             # z = 0.1 plane, robot stays above
        corners_m: [0.5, 1.0, 0.1,  0.5, -1.0, 0.1,  -1.0, -1.0, 0.1,  -1.0, 1.0, 0.1]
        allowed_direction: [0.0, 0.0, 1.0]
        points: [link_2, link_3, link_4, link_5, link_6, link_7, flange]
        activation_distance_m: 0.05
        gamma: 2.0
        repulsive_stiffness_n_per_m: [10.0]
        damping_ratio: 0.7            # extension: damping along the push (0 = the paper)
