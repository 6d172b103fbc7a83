<!-- The floating parallel-jaw gripper, included inside <worldbody>. The hand's frame origin is the
     tool centre point, midway between the two gel pads; the gripper points along the hand's -z and
     the fingers close along its y. The hand follows the mocap body through a weld (common.xml). -->
<mujoco>
  <!-- Gripper geoms are in group 1: the camera renders them, the tactile rays skip them (no gripper
       part can enter the other pad's gel: finger-finger contact is excluded in common.xml). -->
  <body name="hand" pos="0 0 0.2" gravcomp="1">
    <freejoint name="hand"/>
    <inertial pos="0 0 0.09" mass="0.6" diaginertia="0.002 0.002 0.002"/>
    <geom name="palm" group="1" type="box" pos="0 0 0.085" size="0.02 0.06 0.012" rgba="0.3 0.3 0.35 1"/>
    <geom name="wrist" group="1" type="cylinder" pos="0 0 0.12" size="0.02 0.025" rgba="0.3 0.3 0.35 1"/>
    <body name="finger_left" childclass="finger" gravcomp="1">
      <joint name="finger_left" axis="0 1 0" range="0.0005 0.045"/>
      <inertial pos="0 0.01 0.03" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
      <geom name="pad_left" class="gel" group="1" pos="0 0.002 0"/>
      <geom name="link_left" group="1" size="0.012 0.006 0.042" pos="0 0.010 0.031"/>
    </body>
    <body name="finger_right" childclass="finger" gravcomp="1">
      <joint name="finger_right" axis="0 -1 0" range="0.0005 0.045"/>
      <inertial pos="0 -0.01 0.03" mass="0.05" diaginertia="1e-5 1e-5 1e-5"/>
      <geom name="pad_right" class="gel" group="1" pos="0 -0.002 0"/>
      <geom name="link_right" group="1" size="0.012 0.006 0.042" pos="0 -0.010 0.031"/>
    </body>
  </body>
</mujoco>
