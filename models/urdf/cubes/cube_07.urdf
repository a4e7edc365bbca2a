<?xml version="1.0"?>
<robot name="cube_07">
  <link name="cube_07">
    <inertial><mass value="0.07"/><inertia ixx="2.3625e-05" ixy="0" ixz="0" iyy="2.3625e-05" iyz="0" izz="2.3625e-05"/></inertial>
    <visual name="cube_07_visual"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.045 0.045 0.045"/></geometry><material name="cube_07_material"><color rgba="0.130 0.700 0.105 1"/></material></visual>
    <collision name="cube_07_collision"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.045 0.045 0.045"/></geometry></collision>
    <collision name="corner0"><origin xyz="-0.0224 -0.0224 -0.0224"/><geometry><sphere radius="1e-4"/></geometry></collision>
    <collision name="corner1"><origin xyz="-0.0224 -0.0224 0.0224"/><geometry><sphere radius="1e-4"/></geometry></collision>
    <collision name="corner2"><origin xyz="-0.0224 0.0224 -0.0224"/><geometry><sphere radius="1e-4"/></geometry></collision>
    <collision name="corner3"><origin xyz="-0.0224 0.0224 0.0224"/><geometry><sphere radius="1e-4"/></geometry></collision>
    <collision name="corner4"><origin xyz="0.0224 -0.0224 -0.0224"/><geometry><sphere radius="1e-4"/></geometry></collision>
    <collision name="corner5"><origin xyz="0.0224 -0.0224 0.0224"/><geometry><sphere radius="1e-4"/></geometry></collision>
    <collision name="corner6"><origin xyz="0.0224 0.0224 -0.0224"/><geometry><sphere radius="1e-4"/></geometry></collision>
    <collision name="corner7"><origin xyz="0.0224 0.0224 0.0224"/><geometry><sphere radius="1e-4"/></geometry></collision>
  </link>
</robot>
