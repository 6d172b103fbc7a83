<!-- Shared by every task: physics options, render quality, defaults, the table, lights, the
     external camera and the gripper's weld, actuators and contact exclusions.
     Geom groups: 0 = collision geoms the camera sees; 1 = the gripper's own geoms; 2 = visual only
     (no contact); 3 = collision geoms hidden from the camera (inside an opaque housing).
     The camera renders groups 0-2; the tactile rays see groups 0 and 3. -->
<mujoco>
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="5"/>
  <visual>
    <!-- The fast path: no shadows, no multisampling, coarse tessellation of round geoms (about
         0.4 ms a 64x64 frame on a CPU; 18 ms with MuJoCo's defaults, 1.1 ms with fine tessellation). -->
    <quality shadowsize="0" offsamples="0" numslices="12" numstacks="6" numquads="1"/>
    <global offwidth="640" offheight="640"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <default>
    <geom friction="1 0.005 0.0001" condim="4" solref="0.004 1"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
    <default class="hidden">
      <geom group="3"/>
    </default>
    <!-- The gel pad of a GelSight Mini: active area 14.3 mm across (x) x 18.6 mm along the finger
         (z), 4 mm thick (y). MuJoCo's soft contact here only carries the physics (grip, friction);
         the sensor's indentation comes from the material model in envs/tactile.py (elastic
         foundation driven by the measured contact force), not from this contact's penetration. -->
    <default class="gel">
      <geom type="box" size="0.00715 0.002 0.0093" friction="1.2 0.02 0.002" condim="4"
            solref="0.025 1" solimp="0.3 0.95 0.004" rgba="0.25 0.25 0.3 1"/>
    </default>
    <default class="finger">
      <geom type="box" rgba="0.6 0.6 0.65 1"/>
      <joint type="slide" damping="5" armature="0.01"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 -0.3 1.2" dir="0 0.25 -1" diffuse="0.6 0.6 0.6" castshadow="false"/>
    <geom name="table" type="box" pos="0 0 -0.02" size="0.4 0.4 0.02" rgba="0.55 0.45 0.35 1"/>
    <camera name="ext" pos="0 -0.42 0.36" xyaxes="1 0 0 0 0.64 0.77" fovy="45"/>
    <body name="mocap" mocap="true" pos="0 0 0.2"/>
  </worldbody>
  <equality>
    <!-- The hand tracks the commanded target through this weld (envs/base.py states the controller). -->
    <weld body1="mocap" body2="hand" solref="0.02 1" solimp="0.9 0.95 0.001" torquescale="4"/>
  </equality>
  <contact>
    <exclude body1="finger_left" body2="finger_right"/>
  </contact>
  <actuator>
    <!-- Position servo on each finger's half-gap; kp x error = grip force, capped at 40 N. -->
    <position name="finger_left" joint="finger_left" kp="1500" ctrlrange="0.0005 0.045" forcerange="-40 40"/>
    <position name="finger_right" joint="finger_right" kp="1500" ctrlrange="0.0005 0.045" forcerange="-40 40"/>
  </actuator>
</mujoco>
