<mujoco model="lift_bottle">
  <include file="common.xml"/>
  <worldbody>
    <include file="gripper.xml"/>
    <geom name="wall" type="box" pos="0.115 0 0.06" size="0.015 0.22 0.06" rgba="0.7 0.7 0.72 1"/>
    <!-- A bottle lying along x, its base (+x end) towards the wall. Its ballast, and so its centre
         of mass, sits somewhere along the axis (set at reset); the camera cannot see it. -->
    <!-- A capsule: smooth analytic contacts for a heavy rolling body; ends 8.5 cm from the centre. -->
    <body name="bottle" pos="0 0 0.025">
      <freejoint name="bottle"/>
      <inertial pos="0 0 0" mass="0.3" diaginertia="0.0006 0.0006 0.0001"/>
      <geom name="bottle_body" type="capsule" size="0.025 0.06" quat="0.7071068 0 0.7071068 0"
            rgba="0.2 0.55 0.35 1" friction="0.5 0.003 0.0001" solref="0.01 1"/>
      <geom name="bottle_neck" type="cylinder" size="0.011 0.015" pos="-0.09 0 0"
            quat="0.7071068 0 0.7071068 0" rgba="0.2 0.55 0.35 1" friction="0.5 0.003 0.0001" solref="0.01 1"/>
      <geom name="bottle_cap" class="visual" type="cylinder" size="0.012 0.004" pos="-0.107 0 0"
            quat="0.7071068 0 0.7071068 0" rgba="0.85 0.2 0.2 1"/>
    </body>
  </worldbody>
  <contact>
    <!-- Bottle on table: plastic on wood, sliding friction 0.5 (the bottle's own; MuJoCo would
         otherwise take the table's 1.0), the softness MuJoCo would mix from the two geoms, and
         rolling resistance, so that a bottle released with a small sideways speed stops within a
         few mm as a real one does instead of rolling on. -->
    <pair geom1="bottle_body" geom2="table" condim="6" friction="0.5 0.5 0.005 0.001 0.001" solref="0.007 1"/>
    <pair geom1="bottle_neck" geom2="table" condim="6" friction="0.5 0.5 0.005 0.001 0.001" solref="0.007 1"/>
  </contact>
</mujoco>
