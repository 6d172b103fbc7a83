<!-- Pull-out drawer (v1): a drawer in a cabinet fixed on the table slides out towards the camera
     (slide "drawer", along the cabinet's -y, 0 to 0.10 m, an end stop there). Its handle is a
     vertical fin on the drawer's front, pinched from above with the fingers closing across it.

     The runners' resistance (the slide's Coulomb friction, frictionloss) is set at reset from the
     hidden variable (envs/tasks/pull_out_drawer.py); nothing the camera sees depends on it.

     Frames: the body "cabinet" stands on the table at the cabinet's front centre (its front face at
     y = 0 of the body, its inside at +y). The drawer's frame is at its front face's centre; the fin
     protrudes from it along -y. -->
<mujoco model="pull_out_drawer">
  <include file="common.xml"/>
  <default>
    <!-- The handle's hard lacquered fin. priority 1: its parameters set the pads' contacts, so
         friction 0.5 and a stiff contact (solimp 0.99-0.999: a held handle creeps about 0.001 mm a
         step per newton of pull, MuJoCo's soft friction; 0.01 with the default) instead of the gel's soft contact
         (as PullOutKey's head); the sensor's indentation still comes from its material model
         (envs/tactile.py) driven by the contact force. -->
    <default class="handle">
      <geom rgba="0.75 0.72 0.65 1" friction="0.5 0.005 0.0001" priority="1" solimp="0.99 0.999 0.001"/>
    </default>
  </default>
  <worldbody>
    <include file="gripper.xml"/>
    <body name="cabinet" pos="0 0 0">
      <!-- An open box 16 x 14 x 10 cm, its front at y = 0: sides, top, bottom and back. -->
      <geom name="cab_top" type="box" pos="0 0.07 0.095" size="0.08 0.07 0.005" rgba="0.42 0.36 0.3 1"/>
      <geom name="cab_bottom" type="box" pos="0 0.07 0.005" size="0.08 0.07 0.005" rgba="0.42 0.36 0.3 1"/>
      <geom name="cab_left" type="box" pos="-0.075 0.07 0.05" size="0.005 0.07 0.04" rgba="0.42 0.36 0.3 1"/>
      <geom name="cab_right" type="box" pos="0.075 0.07 0.05" size="0.005 0.07 0.04" rgba="0.42 0.36 0.3 1"/>
      <geom name="cab_back" type="box" pos="0 0.135 0.05" size="0.07 0.005 0.04" rgba="0.42 0.36 0.3 1"/>
      <body name="drawer" pos="0 0 0.05">
        <joint name="drawer" type="slide" axis="0 -1 0" range="0 0.10" damping="2" armature="0.05"
               frictionloss="1" solreflimit="0.005 1"
               solreffriction="0.004 1" solimpfriction="0.95 0.99 0.001"/>
        <inertial pos="0 0.06 -0.01" mass="0.6" diaginertia="0.002 0.002 0.002"/>
        <!-- The front panel (visible) and the box behind it (inside the cabinet). -->
        <geom name="front" type="box" pos="0 -0.005 0" size="0.068 0.005 0.038" rgba="0.62 0.5 0.36 1"/>
        <geom name="box_bottom" class="visual" type="box" pos="0 0.06 -0.034" size="0.066 0.06 0.003" rgba="0.55 0.45 0.33 1"/>
        <!-- The handle: a block 40 mm thick (x), 40 mm out from the front (y), 24 mm tall (z). Its
             mount has 2 mm of play across the block and vertically, centred by 100 N/m springs (and
             gravity-compensated), and turns 5 degrees any way on a soft ball joint (0.5 N m/rad),
             so that it follows the small wobble of the hand instead of being dragged across the
             pads: a fixed block would take 1.5 N per mm of sideways wobble off one pad, and a
             wobbling twist would slide both pads along its faces (20 mm from its centre), using
             up the friction that holds the pull. -->
        <body name="handle" pos="0 -0.030 0.01" gravcomp="1">
          <joint name="handle_x" type="slide" axis="1 0 0" range="-0.002 0.002" stiffness="100" damping="0.5" armature="0.002" solreflimit="0.004 1"/>
          <joint name="handle_z" type="slide" axis="0 0 1" range="-0.002 0.002" stiffness="100" damping="0.5" armature="0.002" solreflimit="0.004 1"/>
          <joint name="handle_tilt" type="ball" range="0 0.09" stiffness="0.5" damping="0.005" armature="1e-5" solreflimit="0.004 1"/>
          <inertial pos="0 0 0" mass="0.02" diaginertia="2e-6 2e-6 2e-6"/>
          <geom name="handle" class="handle" type="box" size="0.020 0.020 0.012"/>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- The drawer runs inside the cabinet on its slide; only the handle and the front touch the hand. -->
    <exclude body1="cabinet" body2="drawer"/>
  </contact>
</mujoco>
