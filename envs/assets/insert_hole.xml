<mujoco model="insert_hole">
  <!-- Insert Hole (after UniVTAC): a peg held in the gripper goes into a square bore whose tilt about
       the world y axis is set per episode (body_quat of "bore", InsertHoleEnv._reset_task).
       The camera sees only the level housing (class "visual") and its dark entry square. All the
       collision geometry of the housing (top plates, lower plates, the bore's walls, floor and
       flange) is class "fixture": group 3 like class "hidden", so it collides and the tactile rays
       see it while the camera does not; low friction (0.3) so that the peg slides into the bore.
       Frames: the housing top is at z = 0.07 m; the bore body's origin, the tilt pivot and the
       "entry centre" E, is 8 mm below it at z = 0.062; the bore axis is the bore body's -z.
       Nothing collides above the top face for any tilt in [-30, 30] degrees. -->
  <include file="common.xml"/>
  <default>
    <default class="fixture">  <!-- hidden (group 3) collision boxes of the housing -->
      <geom type="box" group="3" condim="3" friction="0.3 0.005 0.0001" rgba="0.5 0.5 0.5 1"/>
    </default>
  </default>
  <worldbody>
    <include file="gripper.xml"/>

    <!-- The peg: a capsule of radius 8 mm and length 10 cm (tip = the -z end); placed between the
         pads at reset. Its friction with the gel is the gel's (MuJoCo takes the larger). -->
    <body name="peg" pos="0 0 0.12">
      <freejoint name="peg"/>
      <geom name="peg" type="capsule" size="0.008 0.042" mass="0.03" condim="3"
            friction="0.3 0.005 0.0001" rgba="0.85 0.55 0.15 1"/>
    </body>

    <!-- The housing, moved over the table at reset (body_pos). -->
    <body name="fixture" pos="0 0 0">
      <geom name="housing" class="visual" type="box" pos="0 0 0.035" size="0.045 0.035 0.035"
            rgba="0.62 0.64 0.68 1"/>
      <geom name="entry_mark" class="visual" type="box" pos="0 0 0.0703" size="0.016 0.012 0.0003"
            rgba="0.08 0.08 0.1 1"/>
      <!-- Level top plates, z in [0.058, 0.070] (E - 4 mm to E + 8 mm), around an opening of half
           sizes 15.5 x 11.5 mm (wide in x, so that every tilted bore, and a vertical peg, fits through). -->
      <geom name="plate_xp" class="fixture" pos="0.03025 0 0.064" size="0.01475 0.035 0.006"/>
      <geom name="plate_xn" class="fixture" pos="-0.03025 0 0.064" size="0.01475 0.035 0.006"/>
      <geom name="plate_yp" class="fixture" pos="0 0.02325 0.064" size="0.0155 0.01175 0.006"/>
      <geom name="plate_yn" class="fixture" pos="0 -0.02325 0.064" size="0.0155 0.01175 0.006"/>
      <!-- Level lower plates at |x| > 25 mm, z in [0.042, 0.058] (E - 20 mm to E - 4 mm): with the
           bore's flange they leave no gap a peg could slip through beside the bore, whatever the tilt. -->
      <geom name="lower_xp" class="fixture" pos="0.035 0 0.050" size="0.010 0.035 0.008"/>
      <geom name="lower_xn" class="fixture" pos="-0.035 0 0.050" size="0.010 0.035 0.008"/>
      <!-- The bore, tilted about y around the entry centre E (this body's origin): 4 walls (inner half
           width 9 mm: 1 mm of clearance around the 8 mm peg; 5 mm thick) from 10 mm to 55 mm below E along the axis, a floor, and a
           flange around the wall tops. Starting the walls 10 mm below E keeps the mouth's rising edge
           clear of a peg lowered vertically, so that such a peg first meets the top edge of the
           overhanging wall (for |tilt| above about 6 degrees), which pushes its tip towards the
           side the bore leans to. -->
      <body name="bore" pos="0 0 0.062">
        <geom name="wall_xp" class="fixture" pos="0.0115 0 -0.0325" size="0.0025 0.014 0.0225"/>
        <geom name="wall_xn" class="fixture" pos="-0.0115 0 -0.0325" size="0.0025 0.014 0.0225"/>
        <geom name="wall_yp" class="fixture" pos="0 0.0115 -0.0325" size="0.009 0.0025 0.0225"/>
        <geom name="wall_yn" class="fixture" pos="0 -0.0115 -0.0325" size="0.009 0.0025 0.0225"/>
        <geom name="bore_floor" class="fixture" pos="0 0 -0.0565" size="0.014 0.014 0.0015"/>
        <geom name="flange_xp" class="fixture" pos="0.0235 0 -0.0115" size="0.0095 0.035 0.0015"/>
        <geom name="flange_xn" class="fixture" pos="-0.0235 0 -0.0115" size="0.0095 0.035 0.0015"/>
        <geom name="flange_yp" class="fixture" pos="0 0.0245 -0.0115" size="0.014 0.0105 0.0015"/>
        <geom name="flange_yn" class="fixture" pos="0 -0.0245 -0.0115" size="0.014 0.0105 0.0015"/>
      </body>
    </body>
  </worldbody>
</mujoco>
