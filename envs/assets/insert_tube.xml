<mujoco model="insert_tube">
  <!-- Insert Tube (after VT-MUSE's real-robot task): a tube held in the gripper goes through two
       holes. The first is a slot in the top plate of a stand, which the camera sees (class "visual"
       marks); the second is the bore of a socket standing on the stand's inner floor, below the
       top plate, at a hidden offset along the slot (body_pos of "socket", InsertTubeEnv._reset_task).
       The socket's walls rise 20 mm above the floor around the bore, a collar whose outer wall a
       tube swept along the slot meets (its rim). All the stand's collision geometry is class
       "fixture": group 3, so it collides and the tactile rays see it while the camera does not.
       Frames (stand body): inner floor top at z = 0.020, the collar's top at z = 0.040, the top
       plate from z = 0.064 to 0.070 with a slot of half sizes 60 x 7 mm (1 mm of clearance across
       the 12 mm tube). The socket's origin is its bore's axis on the floor. -->
  <include file="common.xml"/>
  <default>
    <default class="fixture">  <!-- hidden (group 3) collision boxes of the stand and the socket -->
      <geom type="box" group="3" condim="3" friction="0.3 0.005 0.0001" rgba="0.5 0.5 0.5 1"/>
    </default>
  </default>
  <worldbody>
    <include file="gripper.xml"/>

    <!-- The tube: a capsule of radius 6 mm and length 10 cm (tip = the -z end); placed between the
         pads at reset. Its friction with the gel is the gel's (MuJoCo takes the larger). -->
    <body name="tube" pos="0 0 0.15">
      <freejoint name="tube"/>
      <geom name="tube" type="capsule" size="0.006 0.044" mass="0.02" condim="3"
            friction="0.3 0.005 0.0001" rgba="0.2 0.55 0.85 1"/>
    </body>

    <!-- The stand, moved over the table at reset (body_pos). The camera sees an opaque box and the
         dark slot on its top face. -->
    <body name="stand" pos="0 0 0">
      <geom name="stand_box" class="visual" type="box" pos="0 0 0.035" size="0.075 0.03 0.035" rgba="0.62 0.64 0.68 1"/>
      <geom name="slot_mark" class="visual" type="box" pos="0 0 0.0703" size="0.06 0.007 0.0003" rgba="0.08 0.08 0.1 1"/>
      <!-- The top plate around the slot (the first hole). -->
      <geom name="plate_yp" class="fixture" pos="0 0.0185 0.067" size="0.075 0.0115 0.003"/>
      <geom name="plate_yn" class="fixture" pos="0 -0.0185 0.067" size="0.075 0.0115 0.003"/>
      <geom name="plate_xp" class="fixture" pos="0.0675 0 0.067" size="0.0075 0.007 0.003"/>
      <geom name="plate_xn" class="fixture" pos="-0.0675 0 0.067" size="0.0075 0.007 0.003"/>
      <geom name="floor" class="fixture" pos="0 0 0.015" size="0.075 0.03 0.005"/>
      <!-- The socket (the second hole): four walls around a square bore of inner half width 7 mm
           (1 mm of clearance around the tube), 3 mm thick, from the floor up to z = 0.040. -->
      <body name="socket" pos="0 0 0.020">
        <geom name="wall_xp" class="fixture" pos="0.0085 0 0.010" size="0.0015 0.010 0.010"/>
        <geom name="wall_xn" class="fixture" pos="-0.0085 0 0.010" size="0.0015 0.010 0.010"/>
        <geom name="wall_yp" class="fixture" pos="0 0.0085 0.010" size="0.007 0.0015 0.010"/>
        <geom name="wall_yn" class="fixture" pos="0 -0.0085 0.010" size="0.007 0.0015 0.010"/>
      </body>
    </body>
  </worldbody>
</mujoco>
