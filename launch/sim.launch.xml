<?xml version="1.0"?>
<!-- Simulation: the MuJoCo sim and the controller, optionally the recorder, the goal
     trajectory, robot_state_publisher (the packaged URDF) and RViz (the packaged view).
     ros2 launch energy_aware_controller sim.launch.xml [namespace:=arm1] [rviz:=false] ... -->
<launch>
  <arg name="namespace" default="" description="namespace of every node and topic ('' = none)"/>
  <arg name="params_file" default="$(find-pkg-share energy_aware_controller)/config/iiwa7.yaml"
       description="controller parameter file (keyed /**/controller)"/>
  <arg name="clock_mode" default="realtime" description="sim clock: realtime or lockstep"/>
  <arg name="loop_delay_ticks" default="2"
       description="the controller's loop_delay_ticks: 2 for the real-time sim (its answers land 1-2 states late on a busy machine), 0 with clock_mode:=lockstep"/>
  <arg name="publish_every_n_steps" default="2"
       description="the sim publishes joint_states every N 1 ms physics steps (2: a 500 Hz loop, which a busy 2-core machine keeps up with in real time)"/>
  <arg name="loop_period_s" default="0.002"
       description="the controller's loop_period_s: publish_every_n_steps times the 1 ms step"/>
  <arg name="use_sim_time" default="false" description="nodes follow the sim's /clock (needed with clock_mode:=lockstep)"/>
  <arg name="recorder" default="false" description="record to an MCAP file"/>
  <arg name="output_path" default="recordings/" description="recorder: file, or directory for a timestamped file"/>
  <arg name="trajectory" default="false" description="play a goal trajectory on goal_pose"/>
  <arg name="trajectory_name" default="multi_cartesian_constraints" description="packaged trajectory (config/trajectories)"/>
  <arg name="robot_state_publisher" default="true" description="publish TF of the arm from joint_states"/>
  <arg name="rviz" default="true" description="start RViz with the packaged view"/>
  <arg name="rviz_config" default="$(find-pkg-share energy_aware_controller)/config/energy_aware_controller.rviz"
       description="RViz configuration"/>

  <group>
    <push-ros-namespace namespace="$(var namespace)"/>
    <node pkg="energy_aware_controller" exec="sim" name="sim" output="screen">
      <param name="clock_mode" value="$(var clock_mode)" type="str"/>
      <param name="publish_every_n_steps" value="$(var publish_every_n_steps)"/>
      <param name="use_sim_time" value="$(var use_sim_time)"/>
    </node>
    <node pkg="energy_aware_controller" exec="controller" name="controller" output="screen">
      <param from="$(var params_file)"/>
      <param name="loop_delay_ticks" value="$(var loop_delay_ticks)"/>
      <param name="loop_period_s" value="$(var loop_period_s)"/>
      <param name="use_sim_time" value="$(var use_sim_time)"/>
    </node>
    <node pkg="energy_aware_controller" exec="recorder" name="recorder" output="screen" if="$(var recorder)">
      <param name="output_path" value="$(var output_path)" type="str"/>
      <param name="use_sim_time" value="$(var use_sim_time)"/>
    </node>
    <node pkg="energy_aware_controller" exec="trajectory" name="trajectory" output="screen" if="$(var trajectory)">
      <param name="trajectory" value="$(var trajectory_name)" type="str"/>
      <param name="use_sim_time" value="$(var use_sim_time)"/>
    </node>
    <node pkg="robot_state_publisher" exec="robot_state_publisher" name="robot_state_publisher" output="screen"
          if="$(var robot_state_publisher)">
      <param name="robot_description"
             value="$(file-content $(find-pkg-share energy_aware_controller)/urdf/iiwa7.urdf)" type="str"/>
      <param name="use_sim_time" value="$(var use_sim_time)"/>
    </node>
    <node pkg="rviz2" exec="rviz2" name="rviz2" output="log" args="-d $(var rviz_config)" if="$(var rviz)">
      <param name="use_sim_time" value="$(var use_sim_time)"/>
    </node>
  </group>
</launch>
