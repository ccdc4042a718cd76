<?xml version="1.0"?>
<!-- A made-up 6-joint arm for the pbds example (examples/urdf_arm_reach.py): links are
     capped cylinders along z, the arm stands upright at q = 0. Public domain (CC0). -->
<robot name="arm6">
  <link name="base">
    <collision><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.08" length="0.1"/></geometry></collision>
  </link>
  <link name="shoulder">
    <collision><origin xyz="0 0 0.080"/><geometry><cylinder radius="0.06" length="0.16"/></geometry></collision>
  </link>
  <joint name="shoulder_joint" type="revolute">
    <parent link="base"/><child link="shoulder"/>
    <origin xyz="0 0 0.100"/><axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" velocity="2.1" effort="150"/>
  </joint>
  <link name="upper_arm">
    <collision><origin xyz="0 0 0.210"/><geometry><cylinder radius="0.055" length="0.42"/></geometry></collision>
  </link>
  <joint name="upper_arm_joint" type="revolute">
    <parent link="shoulder"/><child link="upper_arm"/>
    <origin xyz="0 0 0.160"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" velocity="2.1" effort="150"/>
  </joint>
  <link name="forearm">
    <collision><origin xyz="0 0 0.195"/><geometry><cylinder radius="0.045" length="0.39"/></geometry></collision>
  </link>
  <joint name="forearm_joint" type="revolute">
    <parent link="upper_arm"/><child link="forearm"/>
    <origin xyz="0 0 0.420"/><axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" velocity="3.1" effort="150"/>
  </joint>
  <link name="wrist_1">
    <collision><origin xyz="0 0 0.060"/><geometry><cylinder radius="0.04" length="0.12"/></geometry></collision>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm"/><child link="wrist_1"/>
    <origin xyz="0 0 0.390"/><axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" velocity="3.1" effort="28"/>
  </joint>
  <link name="wrist_2">
    <collision><origin xyz="0 0 0.050"/><geometry><cylinder radius="0.04" length="0.1"/></geometry></collision>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1"/><child link="wrist_2"/>
    <origin xyz="0 0 0.120"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" velocity="3.1" effort="28"/>
  </joint>
  <link name="tool">
    <collision><origin xyz="0 0 0.040"/><geometry><cylinder radius="0.035" length="0.08"/></geometry></collision>
  </link>
  <joint name="tool_joint" type="revolute">
    <parent link="wrist_2"/><child link="tool"/>
    <origin xyz="0 0 0.100"/><axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" velocity="3.1" effort="28"/>
  </joint>
  <link name="tcp"/>
  <joint name="tcp_joint" type="fixed">
    <parent link="tool"/><child link="tcp"/><origin xyz="0 0 0.08"/>
  </joint>
</robot>
