<mujoco model="insert_hdmi">
  <!-- A flat connector plug, held in the gripper, goes into a rectangular slot: a receptacle
       mounted behind a fixed panel cutout.
       Plug frame: origin at the grasp point (the tool centre point at reset), insertion axis =
       plug -z, the 20 mm side of the tip along plug x, the 8 mm side along plug y. The housing
       spans plug z -6..+12 mm: its lower end lies on the pads (18.6 mm long, centred on the
       origin), its upper end beyond them; the tip spans -16..-46 mm (out of the pads' rays; the neck between
       them has no geometry).
       Panel frame (world body, fixed): the cutout's centre at the socket's NOMINAL slot axis
       (0, 0.02) m. Receptacle frame: origin at the slot's axis on the table top (z = 0); the slot's
       22 mm side along world x. The task moves the receptacle by the hidden socket offset at reset.

       What the camera sees (rendered groups 0-2) never depends on the hidden variables: the panel
       (group 0) and the dark floor of its cutout (group 2) are fixed; the receptacle inside the
       cutout and the plug's tip are collision geoms in group 3 (hidden from the camera, seen by
       the tactile rays), like a port in the shadow of a bezel and a tip hidden in the gripper's
       view. The plug's housing (group 0) sits between the fingers, which occlude it. -->
  <include file="common.xml"/>
  <default>
    <default class="socket">
      <geom type="box" condim="3" friction="0.3 0.005 0.0001" solref="0.004 1" solimp="0.95 0.99 0.001"
            rgba="0.22 0.24 0.28 1"/>
      <default class="receptacle">
        <geom group="3"/>
      </default>
    </default>
  </default>
  <worldbody>
    <include file="gripper.xml"/>
    <!-- The panel: 25 mm tall, 80 x 56 mm, around a 36 x 24 mm cutout centred on the nominal slot
         axis (0, 0.02). The cutout is larger than the slot's mouth at any offset (22 x 10 mm
         +-5 mm), so the receptacle's position cannot be seen at its edges. -->
    <body name="panel" pos="0 0.02 0">
      <geom name="panel_px" class="socket" pos="0.029 0 0.0125" size="0.011 0.028 0.0125"/>
      <geom name="panel_mx" class="socket" pos="-0.029 0 0.0125" size="0.011 0.028 0.0125"/>
      <geom name="panel_py" class="socket" pos="0 0.020 0.0125" size="0.018 0.008 0.0125"/>
      <geom name="panel_my" class="socket" pos="0 -0.020 0.0125" size="0.018 0.008 0.0125"/>
      <geom name="cutout_floor" class="visual" type="box" pos="0 0 0.0005" size="0.018 0.012 0.0005"
            rgba="0.02 0.02 0.025 1"/>
    </body>
    <!-- The receptacle: four walls around a 22 x 10 mm slot, 25 mm deep (1 mm clearance per side
         around the 20 x 8 mm tip), with a 2 mm x 45 deg chamfer at the mouth; its top face is
         flush with the panel's. Each wall is a lower inner strip (up to 23 mm), an outer part
         (full height, 12 mm thick so that it fills the cutout at any offset) and a chamfer box
         whose face runs from the slot edge at 23 mm to 2 mm outwards at 25 mm. -->
    <body name="socket" pos="0 0.02 0">
      <!-- walls at +-y (the long sides, along x) -->
      <geom name="wall_py_in" class="receptacle" pos="0 0.006 0.0115" size="0.023 0.001 0.0115"/>
      <geom name="wall_py_out" class="receptacle" pos="0 0.013 0.0125" size="0.023 0.006 0.0125"/>
      <geom name="cham_py" class="receptacle" pos="0 0.0065 0.0235" size="0.023 0.001414 0.000707"
            euler="0.7853982 0 0"/>
      <geom name="wall_my_in" class="receptacle" pos="0 -0.006 0.0115" size="0.023 0.001 0.0115"/>
      <geom name="wall_my_out" class="receptacle" pos="0 -0.013 0.0125" size="0.023 0.006 0.0125"/>
      <geom name="cham_my" class="receptacle" pos="0 -0.0065 0.0235" size="0.023 0.001414 0.000707"
            euler="-0.7853982 0 0"/>
      <!-- walls at +-x (the short sides, along y, between the long walls) -->
      <geom name="wall_px_in" class="receptacle" pos="0.012 0 0.0115" size="0.001 0.005 0.0115"/>
      <geom name="wall_px_out" class="receptacle" pos="0.018 0 0.0125" size="0.005 0.005 0.0125"/>
      <geom name="cham_px" class="receptacle" pos="0.0125 0 0.0235" size="0.001414 0.005 0.000707"
            euler="0 -0.7853982 0"/>
      <geom name="wall_mx_in" class="receptacle" pos="-0.012 0 0.0115" size="0.001 0.005 0.0115"/>
      <geom name="wall_mx_out" class="receptacle" pos="-0.018 0 0.0125" size="0.005 0.005 0.0125"/>
      <geom name="cham_mx" class="receptacle" pos="-0.0125 0 0.0235" size="0.001414 0.005 0.000707"
            euler="0 0.7853982 0"/>
    </body>
    <!-- The plug (8 g): a 20 x 8 x 30 mm tip (group 3: hidden from the camera) below an
         8 x 20 x 18 mm cable housing (8 mm along x, narrower than the 14.3 mm pads, so that its
         imprint is a band with two edges and an end, turned on the pad by the grasp angle; 20 mm
         between the pads). -->
    <body name="plug" pos="0 0 0.1">
      <freejoint name="plug"/>
      <geom name="plug_housing" type="box" pos="0 0 0.003" size="0.004 0.010 0.009" density="800" friction="0.3 0.005 0.0001"
            rgba="0.08 0.08 0.09 1"/>
      <geom name="plug_tip" class="hidden" type="box" pos="0 0 -0.031" size="0.010 0.004 0.015" density="1200"
            condim="3" friction="0.3 0.005 0.0001" rgba="0.75 0.76 0.8 1"/>
    </body>
  </worldbody>
</mujoco>
