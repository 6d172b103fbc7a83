<mujoco model="insert_hdmi">
  <!-- A flat connector plug, held in the gripper, goes into a rectangular slot in a socket block.
       Plug frame: origin at the centre of the cable housing (the part the pads grip), insertion
       axis = plug -z, the 20 mm side of the tip along plug x, the 8 mm side along plug y.
       Socket frame: origin at the slot's axis on the table top (z = 0); the slot's 22 mm side
       along world x. The task sets the socket's position and the plug's pose at reset. -->
  <include file="common.xml"/>
  <default>
    <default class="socket">
      <geom type="box" condim="3" friction="0.3 0.005 0.0001" solref="0.004 1" solimp="0.95 0.99 0.001"
            rgba="0.22 0.24 0.28 1"/>
    </default>
  </default>
  <worldbody>
    <include file="gripper.xml"/>
    <!-- The socket: four walls 8 mm thick, 25 mm tall, around a 22 x 10 mm slot (1 mm clearance per
         side around the 20 x 8 mm tip), with a 2 mm x 45 deg chamfer at the mouth. Each wall is a
         lower inner strip (up to 23 mm), an outer part (full height) and a chamfer box whose face
         runs from the slot edge at 23 mm to 2 mm outwards at 25 mm. The slot's floor is the table. -->
    <body name="socket" pos="0 0.02 0">
      <!-- walls at +-y (the long sides, along x) -->
      <geom name="wall_py_in" class="socket" pos="0 0.006 0.0115" size="0.019 0.001 0.0115"/>
      <geom name="wall_py_out" class="socket" pos="0 0.010 0.0125" size="0.019 0.003 0.0125"/>
      <geom name="cham_py" class="socket" pos="0 0.0065 0.0235" size="0.011 0.001414 0.000707"
            euler="0.7853982 0 0"/>
      <geom name="wall_my_in" class="socket" pos="0 -0.006 0.0115" size="0.019 0.001 0.0115"/>
      <geom name="wall_my_out" class="socket" pos="0 -0.010 0.0125" size="0.019 0.003 0.0125"/>
      <geom name="cham_my" class="socket" pos="0 -0.0065 0.0235" size="0.011 0.001414 0.000707"
            euler="-0.7853982 0 0"/>
      <!-- walls at +-x (the short sides, along y, between the long walls) -->
      <geom name="wall_px_in" class="socket" pos="0.012 0 0.0115" size="0.001 0.005 0.0115"/>
      <geom name="wall_px_out" class="socket" pos="0.016 0 0.0125" size="0.003 0.005 0.0125"/>
      <geom name="cham_px" class="socket" pos="0.0125 0 0.0235" size="0.001414 0.005 0.000707"
            euler="0 -0.7853982 0"/>
      <geom name="wall_mx_in" class="socket" pos="-0.012 0 0.0115" size="0.001 0.005 0.0115"/>
      <geom name="wall_mx_out" class="socket" pos="-0.016 0 0.0125" size="0.003 0.005 0.0125"/>
      <geom name="cham_mx" class="socket" pos="-0.0125 0 0.0235" size="0.001414 0.005 0.000707"
            euler="0 0.7853982 0"/>
      <!-- a flat base plate around the socket, for looks -->
      <geom name="socket_base" class="visual" type="box" pos="0 0 0.0005" size="0.03 0.022 0.0005"
            rgba="0.15 0.16 0.18 1"/>
    </body>
    <!-- The plug (12 g): a 20 x 8 x 30 mm tip below a 16 x 16 x 32 mm cable housing. -->
    <body name="plug" pos="0 0 0.1">
      <freejoint name="plug"/>
      <geom name="plug_housing" type="box" size="0.008 0.008 0.016" density="800" friction="0.3 0.005 0.0001"
            rgba="0.08 0.08 0.09 1"/>
      <geom name="plug_tip" type="box" pos="0 0 -0.031" size="0.010 0.004 0.015" density="1200" condim="3"
            friction="0.3 0.005 0.0001" rgba="0.75 0.76 0.8 1"/>
      <geom name="plug_cable" class="visual" type="cylinder" pos="0 0 0.026" size="0.003 0.01"
            rgba="0.08 0.08 0.09 1"/>
    </body>
  </worldbody>
</mujoco>
