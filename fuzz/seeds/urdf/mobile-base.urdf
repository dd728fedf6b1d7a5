<?xml version="1.0"?>
<!-- A differential-drive base with a head camera, in the shape of the robots Habitat evaluates (LoCoBot-like
     proportions). Written for mcnav's fuzz seeds; same licence as mcnav. -->
<robot name="mobile_base">
  <link name="base_link">
    <collision>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.175" length="0.12"/>
      </geometry>
    </collision>
  </link>
  <link name="plate">
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <mesh filename="plate.obj" scale="1 1 1"/>
      </geometry>
    </collision>
  </link>
  <joint name="base_plate" type="fixed">
    <parent link="base_link"/>
    <child link="plate"/>
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
  </joint>
  <link name="mast">
    <collision>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry>
        <box size="0.04 0.04 0.4"/>
      </geometry>
    </collision>
  </link>
  <joint name="plate_mast" type="revolute">
    <parent link="plate"/>
    <child link="mast"/>
    <origin xyz="-0.05 0 0.01" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.57" upper="1.57" effort="1" velocity="1"/>
  </joint>
  <link name="camera_link">
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.03"/>
      </geometry>
    </collision>
  </link>
  <joint name="mast_camera" type="fixed">
    <parent link="mast"/>
    <child link="camera_link"/>
    <origin xyz="0.03 0 0.63" rpy="0 0.2 0"/>
  </joint>
</robot>
