<?xml version="1.0"?>
<!-- The real robot: fri_bridge (FRI to the KUKA controller) and the controller, which adds
     g(q) itself while the bridge removes it again (docs/real_robot.md); optionally the
     MuJoCo-backed FRI robot emulator in place of the robot, the recorder and
     robot_state_publisher.
     ros2 launch energy_aware_controller hardware.launch.xml remote_host:=192.170.10.2
     ros2 launch energy_aware_controller hardware.launch.xml emulator:=true -->
<launch>
  <arg name="namespace" default="" description="namespace of every node and topic ('' = none)"/>
  <arg name="params_file" default="$(find-pkg-share energy_aware_controller)/config/iiwa7.yaml"
       description="controller parameter file (keyed /**/controller)"/>
  <arg name="fri_version" default="1.15" description="FRI version of the robot's Sunrise installation"/>
  <arg name="remote_host" default="" description="robot controller (KONI) address; '' = accept any sender"/>
  <arg name="port" default="30200" description="local UDP port of the bridge (the Sunrise side sends to it)"/>
  <arg name="loop_period_s" default="0.001"
       description="the controller's loop_period_s: the robot's FRI send period in s (0.002 for 2 ms)"/>
  <arg name="emulator" default="false" description="start fri_robot, the MuJoCo FRI robot emulator, on localhost"/>
  <arg name="recorder" default="false" description="record to an MCAP file"/>
  <arg name="output_path" default="recordings/" description="recorder: file, or directory for a timestamped file"/>
  <arg name="robot_state_publisher" default="true" description="publish TF of the arm from joint_states"/>

  <group>
    <push-ros-namespace namespace="$(var namespace)"/>
    <node pkg="energy_aware_controller" exec="controller" name="controller" output="screen">
      <param from="$(var params_file)"/>
      <param name="compensate_gravity" value="true"/>
      <param name="loop_period_s" value="$(var loop_period_s)"/>
    </node>
    <node pkg="energy_aware_controller" exec="fri_bridge" name="fri_bridge" output="screen">
      <param name="fri_version" value="$(var fri_version)" type="str"/>
      <param name="remote_host" value="$(var remote_host)" type="str"/>
      <param name="port" value="$(var port)"/>
      <param name="remove_gravity" value="true"/>
      <param name="controller_node" value="controller" type="str"/>
    </node>
    <node pkg="energy_aware_controller" exec="fri_robot" name="fri_robot" output="screen" if="$(var emulator)">
      <param name="fri_version" value="$(var fri_version)" type="str"/>
      <param name="client_host" value="127.0.0.1" type="str"/>
      <param name="client_port" value="$(var port)"/>
    </node>
    <node pkg="energy_aware_controller" exec="recorder" name="recorder" output="screen" if="$(var recorder)">
      <param name="output_path" value="$(var output_path)" type="str"/>
    </node>
    <node pkg="robot_state_publisher" exec="robot_state_publisher" name="robot_state_publisher" output="screen"
          if="$(var robot_state_publisher)">
      <param name="robot_description"
             value="$(file-content $(find-pkg-share energy_aware_controller)/urdf/iiwa7.urdf)" type="str"/>
    </node>
  </group>
</launch>
