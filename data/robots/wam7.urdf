<?xml version="1.0"?>
<!-- A 7-axis cable-driven arm with the kinematics of the Barrett WAM, built from its published
     standard Denavit-Hartenberg table (a, alpha, d per joint: 0,-90,0 / 0,90,0 / 0.045,-90,0.55 /
     -0.045,90,0 / 0,-90,0.3 / 0,90,0 / 0,0,0.06 [m, deg]) with the base 0.346 m below joint 2. Each
     joint's origin holds the constant part Tz(d) Tx(a) Rx(alpha) of the DH row before it. Zero pose:
     the arm straight up. Joint limits as published for the WAM. For elmcal's 7-joint tests and
     twins; not Barrett data. -->
<robot name="wam7">
  <link name="base_link"/>
  <link name="link1"/>
  <link name="link2"/>
  <link name="link3"/>
  <link name="link4"/>
  <link name="link5"/>
  <link name="link6"/>
  <link name="link7"/>
  <link name="flange"/>
  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.346" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="60" velocity="1.5"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.0" upper="2.0" effort="60" velocity="1.5"/>
  </joint>
  <joint name="j3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="45" velocity="1.5"/>
  </joint>
  <joint name="j4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0.045 0 0.55" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.9" upper="3.1" effort="30" velocity="1.5"/>
  </joint>
  <joint name="j5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="-0.045 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-4.76" upper="1.24" effort="10" velocity="2.0"/>
  </joint>
  <joint name="j6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0.3" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="1.6" effort="10" velocity="2.0"/>
  </joint>
  <joint name="j7" type="revolute">
    <parent link="link6"/><child link="link7"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="5" velocity="2.5"/>
  </joint>
  <joint name="flange_fixed" type="fixed">
    <parent link="link7"/><child link="flange"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
  </joint>
</robot>
