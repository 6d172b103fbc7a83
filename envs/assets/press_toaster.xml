<!-- Press toaster (v1): a toaster on the table with a spring-loaded lever on its -x side. The
     lever slides down (slide "lever", q = depth below its rest, m; a 100 N/m return spring with no
     preload, so it rests at q = 0) and latches at a hidden depth.

     Everything inside the opaque housing is hidden (group 3, never rendered):
     - the carriage, a plate that travels with the lever, carrying the latch's tooth: a box turned
       35 deg about y so that one edge protrudes 1.5 mm from the plate's face, with a ramp below it
       (35 deg from the vertical) and a catch above it (35 deg from the horizontal);
     - the catch's spring ball (a 2 mm ball on a horizontal slide, 2000 N/m, pressed with about 4 N
       onto the plate), fixed in the housing at the hidden height of the latch (body_pos of "catch",
       PressToasterEnv._reset_task). Pressed down, the tooth's ramp pushes the ball out (resistance);
       when the tooth's edge passes the ball's centre the ball snaps in over the catch face, pushing
       the lever on (the click) and then holding it up: the lever is latched.
     The tooth and the ball touch only each other (contype/conaffinity 2). The lever hangs on a rail
     body with 1.5 mm of play along x (slide "lever_play", centred by 5000 N/m): the ball's
     horizontal push moves the knob along the pad as the ramp compresses the ball, and back at the
     click (the shear event).
     The lever's travel ends at a hidden stop (the joint's upper limit, set at reset 4.5 mm past the
     latch); the jointlimitfrc sensor reads how hard it is pressed on (an over-pressed toaster jams).

     Frames: the body "toaster" stands on the table; its housing's -x face is at x = -0.04. The
     lever's frame is at the knob's centre, 20 mm outside that face and 0.15 m above the table at
     q = 0; the plate's face is 50 mm into the lever's +x (10 mm inside the housing), the tooth's
     edge at the lever frame's height. -->
<mujoco model="press_toaster">
  <include file="common.xml"/>
  <default>
    <!-- The lever's hard plastic knob: priority 1 sets the pads' contacts (stiff, friction 0.5), as
         the key head's does (pull_out_key.xml). -->
    <default class="knob">
      <geom rgba="0.12 0.12 0.14 1" friction="0.5 0.005 0.0001" priority="1" solref="0.01 1"/>
    </default>
    <default class="latch">
      <geom group="3" contype="2" conaffinity="2" condim="3" friction="0.05 0.005 0.0001" solref="0.004 1"
            solimp="0.95 0.99 0.0005" rgba="0.3 0.3 0.3 1"/>
    </default>
  </default>
  <worldbody>
    <include file="gripper.xml"/>
    <body name="toaster" pos="0 0 0">
      <geom name="housing" type="box" pos="0 0 0.085" size="0.04 0.055 0.085" rgba="0.78 0.78 0.8 1"/>
      <geom name="bread_slot_a" class="visual" type="box" pos="0 0.02 0.1702" size="0.03 0.006 0.0003" rgba="0.1 0.1 0.1 1"/>
      <geom name="bread_slot_b" class="visual" type="box" pos="0 -0.02 0.1702" size="0.03 0.006 0.0003" rgba="0.1 0.1 0.1 1"/>
      <!-- The lever's slot in the -x face: the same for every episode (it shows the travel, not the latch). -->
      <geom name="lever_slot" class="visual" type="box" pos="-0.0402 0 0.132" size="0.0003 0.003 0.024" rgba="0.1 0.1 0.1 1"/>
      <body name="catch" pos="-0.0075 0 0.13">
        <joint name="catch" type="slide" axis="-1 0 0" range="-0.003 0.0025" stiffness="2000" springref="0.0031"
               damping="2" armature="0.05" solreflimit="0.004 1" solimplimit="0.95 0.99 0.0005"/>
        <inertial pos="0 0 0" mass="0.002" diaginertia="1e-8 1e-8 1e-8"/>
        <geom name="catch_ball" class="latch" type="sphere" size="0.002"/>
      </body>
      <body name="lever_rail" pos="-0.06 0 0.15" gravcomp="1">
        <joint name="lever_play" type="slide" axis="1 0 0" range="-0.0015 0.0015" stiffness="5000" damping="2" armature="0.002" solreflimit="0.005 1"/>
        <inertial pos="0 0 0" mass="0.005" diaginertia="1e-7 1e-7 1e-7"/>
      <body name="lever" pos="0 0 0" gravcomp="1">
        <joint name="lever" type="slide" axis="0 0 -1" range="-0.002 0.04" stiffness="100" springref="0"
               damping="3" armature="0.002" solreflimit="0.005 1"/>
        <inertial pos="0.02 0 0" mass="0.02" diaginertia="1e-6 1e-6 1e-6"/>
        <!-- The knob, pressed by a pad: a capsule across the pad (8 mm long, 4 mm radius), smaller
             than the pad so that its ends show in the tactile image. -->
        <geom name="knob" class="knob" type="capsule" fromto="0 -0.004 0 0 0.004 0" size="0.004"/>
        <geom name="lever_arm" class="visual" type="box" pos="0.025 0 0" size="0.025 0.002 0.0015" rgba="0.2 0.2 0.22 1"/>
        <geom name="carriage" class="latch" type="box" pos="0.048 0 0" size="0.002 0.006 0.05"/>
        <geom name="tooth" class="latch" type="box" pos="0.045928 0 -0.00098" quat="0.95372 0 0.30071 0" size="0.004 0.005 0.004"/>
      </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="toaster" body2="lever"/>
    <exclude body1="toaster" body2="lever_rail"/>
  </contact>
  <sensor>
    <jointlimitfrc name="stop_force" joint="lever"/>
  </sensor>
</mujoco>
