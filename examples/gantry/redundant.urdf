<?xml version="1.0"?>
<robot name="gantry">
<link name="base"><inertial><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><visual><geometry><box size="0.04 0.04 0.04"/></geometry></visual></link>
<link name="x"><inertial><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><visual><geometry><box size="0.04 0.04 0.04"/></geometry></visual></link>
<link name="y"><inertial><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><visual><geometry><box size="0.04 0.04 0.04"/></geometry></visual></link>
<link name="z"><inertial><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><visual><geometry><box size="0.04 0.04 0.04"/></geometry></visual></link>
<link name="yaw"><inertial><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><visual><geometry><box size="0.04 0.04 0.04"/></geometry></visual></link>
<link name="pitch"><inertial><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><visual><geometry><box size="0.04 0.04 0.04"/></geometry></visual></link>
<link name="tool"><inertial><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><visual><geometry><mesh filename="package://gantry/meshes/wrist.stl"/></geometry></visual></link>
<link name="spin"><inertial><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial><visual><geometry><box size="0.04 0.04 0.04"/></geometry></visual></link>
<joint name="slide_x" type="prismatic"><parent link="base"/><child link="x"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-1.0" upper="0.0" effort="500" velocity="2"/></joint>
<joint name="slide_y" type="prismatic"><parent link="x"/><child link="y"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.5" upper="0.5" effort="500" velocity="2"/></joint>
<joint name="lift" type="prismatic"><parent link="y"/><child link="z"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="0.2" upper="1.2" effort="500" velocity="2"/></joint>
<joint name="yaw" type="revolute"><parent link="z"/><child link="yaw"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.1" upper="3.1" effort="50" velocity="2"/></joint>
<joint name="pitch" type="revolute"><parent link="yaw"/><child link="pitch"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="50" velocity="2"/></joint>
<joint name="roll" type="revolute"><parent link="pitch"/><child link="tool"/><origin xyz="0 0 0" rpy="3.141592653589793 0 0"/><axis xyz="1 0 0"/><limit lower="-3.1" upper="3.1" effort="50" velocity="2"/></joint>
<joint name="spin" type="revolute"><parent link="tool"/><child link="spin"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-0.1" upper="0.1" effort="50" velocity="2"/></joint>
</robot>