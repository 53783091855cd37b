<!--
  balancebot's three nodes for users who start them with ROS 2 tools:

    ros2 launch launch/balancebot.launch.xml                      # realtime, nonlinear plant, tuned preset
    ros2 launch launch/balancebot.launch.xml preset:=paper        # Table 3 gains on the paper's eq. 5 plant
    ros2 launch launch/balancebot.launch.xml hw:=true port:=/dev/ttyACM0 scenario:=quiet
                                                                  # a robot through hw_bridge instead of plant_sim

  The node binaries are Rust executables, not colcon packages: build them with
  `cargo build` with the release profile for the whole workspace (see README) and put target/release on PATH (or set bin_dir:=…).
  Every node reads its own section of the same parameter files, as with ros2 run.
  `balancebot run` does the same from the command line, plus lockstep sim time. To run several
  robots side by side, give each set a namespace by adding the ROS argument `-r __ns:=/robot1` to the commands.
-->
<launch>
  <arg name="config_dir" default="$(dirname)/../config"/>
  <arg name="bin_dir" default="" description="directory of the node binaries, ending in /; empty = PATH"/>
  <arg name="preset" default="nonlinear-12v" description="paper | nonlinear-12v"/>
  <arg name="scenario" default="paper-impulse" description="paper-impulse | initial-tilt | quiet"/>
  <arg name="strategy" default="lqr" description="pd | lqr | smc | flc (switchable at run time)"/>
  <arg name="hw" default="false" description="true: hw_bridge on a serial port closes the loop instead of plant_sim"/>
  <arg name="port" default="/dev/ttyACM0" description="with hw:=true: the microcontroller's serial device (or an mcu_emulator --link path)"/>
  <arg name="arm" default="false" description="with hw:=true: arm the motors once calibrated and upright (else call /hw_bridge/arm)"/>

  <let name="params" value="--params-file $(var config_dir)/robot.yaml --params-file $(var config_dir)/presets/$(var preset).yaml --params-file $(var config_dir)/scenarios/$(var scenario).yaml"/>

  <executable name="plant_sim" unless="$(var hw)" cmd="$(var bin_dir)plant_sim --ros-args $(var params) -p run.time_mode:=realtime" output="screen"/>
  <executable name="hw_bridge" if="$(var hw)" cmd="$(var bin_dir)hw_bridge --ros-args --params-file $(var config_dir)/hw_bridge.yaml -p port:=$(var port) -p arm_on_start:=$(var arm)" output="screen"/>
  <executable name="controller" cmd="$(var bin_dir)controller --ros-args $(var params) -p strategy:=$(var strategy) -p run.time_mode:=realtime" output="screen"/>
  <executable name="disturbance" cmd="$(var bin_dir)disturbance --ros-args $(var params) -p run.time_mode:=realtime" output="screen"/>
</launch>
