<?xml version="1.0"?>
<package format="2">
  <name>hrc_models</name>
  <version>0.1.0</version>
  <description>Models of the hrc-intent packing scene: human torso and left arm, UR5e, soft gripper, table, cubes, box.</description>
  <maintainer email="hrc-intent@example.com">hrc-intent</maintainer>
  <license>MIT</license>
</package>
