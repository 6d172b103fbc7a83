<!-- Pull-out key: a key sits in the slot of a lock housing fixed on the table. It turns about the
     vertical axis (hinge "key_turn", range set per episode: its upper end is the stop) and slides up
     out of the slot (slide "key_lift", 0 to 0.06 m). A pin on the hidden part of the key's blade sits
     under a ward (a hidden box inside the housing) that blocks the withdrawal everywhere except in a
     notch at the stop angle; the ward's body is turned to the stop at reset. The housing is opaque
     and the pin and ward are in group 3, so the camera sees the key's angle but not where the stop is.

     Frames: the body "lock" stands on the table at the housing's centre, its x axis along the
     keyway (slot yaw). The key's frame is at the housing's top face; at key_turn = 0 its x axis (the
     bow's long side) is along the keyway. -->
<mujoco model="pull_out_key">
  <include file="common.xml"/>
  <default>
    <default class="brass">
      <geom rgba="0.85 0.68 0.25 1" friction="1 0.005 0.0001"/>
    </default>
  </default>
  <worldbody>
    <include file="gripper.xml"/>
    <body name="lock" pos="0 0 0">
      <geom name="housing" type="box" pos="0 0 0.0225" size="0.025 0.025 0.0225" rgba="0.45 0.47 0.52 1"/>
      <geom name="plug" class="visual" type="cylinder" pos="0 0 0.0452" size="0.013 0.0003" rgba="0.75 0.6 0.25 1"/>
      <geom name="keyway" class="visual" type="box" pos="0 0 0.0457" size="0.0085 0.0014 0.0003" rgba="0.08 0.08 0.08 1"/>
      <geom name="index_mark" class="visual" type="box" pos="0.019 0 0.0452" size="0.003 0.0008 0.0003" rgba="0.9 0.9 0.9 1"/>
      <!-- The ward: a hidden box under which the key's pin sits; it covers the pin at every angle
           below the stop but leaves a notch at the stop (this body's +x axis, set at reset). Its
           inner edge is 0.5 mm beyond the pin's side (half width 1.5 mm) at the notch, so that the
           pin (reaching 10 mm from the axis) clears it within about 3 deg of the stop. -->
      <body name="ward" pos="0 0 0.021">
        <geom name="ward" class="hidden" type="box" pos="0 -0.011 0" size="0.014 0.009 0.002" rgba="0.3 0.3 0.3 1"/>
      </body>
      <body name="key" pos="0 0 0.045">
        <joint name="key_lift" type="slide" axis="0 0 1" range="0 0.06" damping="0.5" armature="0.01"/>
        <joint name="key_turn" type="hinge" axis="0 0 1" range="-0.0873 1.5708" damping="0.002"
               frictionloss="0.002" armature="0.0001" solreflimit="0.005 1"/>
        <inertial pos="0 0 0.01" mass="0.02" diaginertia="3e-6 3e-6 1e-6"/>
        <!-- The bow, pinched between the pads: 26 x 6 x 26 mm. -->
        <geom name="bow" class="brass" type="box" pos="0 0 0.021" size="0.013 0.003 0.013"/>
        <geom name="neck" class="visual" type="box" pos="0 0 0.004" size="0.005 0.0025 0.004" rgba="0.85 0.68 0.25 1"/>
        <geom name="blade" class="visual" type="box" pos="0 0 -0.02" size="0.005 0.0012 0.02" rgba="0.85 0.68 0.25 1"/>
        <!-- The pin: radially 3-10 mm along the key's x, 4 mm tall; at key_lift = 0 its top is 1 mm
             below the ward's bottom face (lock z 0.018 vs 0.019); it clears the ward's top once
             key_lift > 9 mm. -->
        <geom name="pin" class="hidden" type="box" pos="0.0065 0 -0.029" size="0.0035 0.0015 0.002" rgba="0.3 0.3 0.3 1"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- The key runs inside the housing's volume; only the pin and the ward touch there. -->
    <exclude body1="lock" body2="key"/>
  </contact>
</mujoco>
