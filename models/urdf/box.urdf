<?xml version="1.0"?>
<robot name="box">
  <link name="box">
    <inertial><origin xyz="0 0 0.036"/><mass value="0.8"/><inertia ixx="0.005856" ixy="0" ixz="0" iyy="0.005856" iyz="0" izz="0.0101568"/></inertial>
    <visual name="floor_visual"><origin xyz="0 0 0.004" rpy="0 0 0"/><geometry><box size="0.276 0.276 0.008"/></geometry><material name="floor_material"><color rgba="0.55 0.42 0.28 1"/></material></visual>
    <collision name="floor_collision"><origin xyz="0 0 0.004" rpy="0 0 0"/><geometry><box size="0.276 0.276 0.008"/></geometry></collision>
    <visual name="wall_px_visual"><origin xyz="0.134 0 0.054" rpy="0 0 0"/><geometry><box size="0.008 0.276 0.108"/></geometry><material name="wall_px_material"><color rgba="0.55 0.42 0.28 1"/></material></visual>
    <collision name="wall_px_collision"><origin xyz="0.134 0 0.054" rpy="0 0 0"/><geometry><box size="0.008 0.276 0.108"/></geometry></collision>
    <visual name="wall_nx_visual"><origin xyz="-0.134 0 0.054" rpy="0 0 0"/><geometry><box size="0.008 0.276 0.108"/></geometry><material name="wall_nx_material"><color rgba="0.55 0.42 0.28 1"/></material></visual>
    <collision name="wall_nx_collision"><origin xyz="-0.134 0 0.054" rpy="0 0 0"/><geometry><box size="0.008 0.276 0.108"/></geometry></collision>
    <visual name="wall_py_visual"><origin xyz="0 0.134 0.054" rpy="0 0 0"/><geometry><box size="0.26 0.008 0.108"/></geometry><material name="wall_py_material"><color rgba="0.55 0.42 0.28 1"/></material></visual>
    <collision name="wall_py_collision"><origin xyz="0 0.134 0.054" rpy="0 0 0"/><geometry><box size="0.26 0.008 0.108"/></geometry></collision>
    <visual name="wall_ny_visual"><origin xyz="0 -0.134 0.054" rpy="0 0 0"/><geometry><box size="0.26 0.008 0.108"/></geometry><material name="wall_ny_material"><color rgba="0.55 0.42 0.28 1"/></material></visual>
    <collision name="wall_ny_collision"><origin xyz="0 -0.134 0.054" rpy="0 0 0"/><geometry><box size="0.26 0.008 0.108"/></geometry></collision>
  </link>
</robot>
