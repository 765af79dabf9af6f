<?xml version="1.0"?>
<!--
  COMAU NS 12-1.85 (6 axes, spherical wrist, 1.85 m reach, 12 kg payload).
  Kinematic model for elmcal. Zero pose is Comau's "candle": upper arm and
  forearm vertical. Base frame: X forward, Z up, origin on the base plane.
  Geometry [mm]: base plane -> axis 2: 600; axis 1 -> axis 2: 300;
  upper arm (axis 2 -> axis 3): 700; forearm offset: 185 (towards -X in the
  candle); axis 3 -> wrist centre along axis 4: 830; wrist centre -> flange: 135.
  Axis directions: A1 -Z, A2 +Y, A3 -Y, A4 -Z(forearm), A5 +Y, A6 -Z(flange).
  Reproduces the joint/position pairs of the thesis's Appendix A to 0.01 mm.
-->
<robot name="comau_ns12_185">
  <link name="base_link"/>
  <link name="link1"/>
  <link name="link2"/>
  <link name="link3"/>
  <link name="link4"/>
  <link name="link5"/>
  <link name="link6"/>
  <link name="flange"/>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="1000" velocity="2.96"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.300 0 0.600" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.04719755119660" upper="2.70526034059121" effort="1000" velocity="2.96"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.700" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.96705972839036" upper="1.91986217719376" effort="1000" velocity="2.96"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="-0.185 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-47.1238898038469" upper="47.1238898038469" effort="200" velocity="7.85"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.830" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09439510239320" upper="2.09439510239320" effort="200" velocity="7.85"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-47.1238898038469" upper="47.1238898038469" effort="100" velocity="12.2"/>
  </joint>
  <joint name="flange_fixed" type="fixed">
    <parent link="link6"/>
    <child link="flange"/>
    <origin xyz="0 0 0.135" rpy="0 0 0"/>
  </joint>
</robot>
