<?xml version="1.0"?>
<robot name="table">
  <link name="table_top">
    <inertial><mass value="30"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual name="top_visual"><origin xyz="0 0 -0.02" rpy="0 0 0"/><geometry><box size="0.9 1.2 0.04"/></geometry><material name="top_material"><color rgba="0.72 0.58 0.42 1"/></material></visual>
    <collision name="top_collision"><origin xyz="0 0 -0.02" rpy="0 0 0"/><geometry><box size="0.9 1.2 0.04"/></geometry></collision>
    <visual name="leg0_visual"><origin xyz="0.4 0.55 -0.47" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.86"/></geometry><material name="leg0_material"><color rgba="0.35 0.25 0.18 1"/></material></visual>
    <visual name="leg1_visual"><origin xyz="0.4 -0.55 -0.47" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.86"/></geometry><material name="leg1_material"><color rgba="0.35 0.25 0.18 1"/></material></visual>
    <visual name="leg2_visual"><origin xyz="-0.4 0.55 -0.47" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.86"/></geometry><material name="leg2_material"><color rgba="0.35 0.25 0.18 1"/></material></visual>
    <visual name="leg3_visual"><origin xyz="-0.4 -0.55 -0.47" rpy="0 0 0"/><geometry><box size="0.05 0.05 0.86"/></geometry><material name="leg3_material"><color rgba="0.35 0.25 0.18 1"/></material></visual>
  </link>
</robot>
