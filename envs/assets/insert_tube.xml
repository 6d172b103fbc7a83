<mujoco model="insert_tube">
  <!-- Insert Tube (after VT-MUSE's real-robot task): a tube held in the gripper goes through two
       holes. The first is a slot in the top plate of a stand, which the camera sees (class "visual"
       marks); the second is the bore of a socket below it, mounted on a board that fills the stand
       under the slot, at a hidden offset along the slot (body_pos of "socket",
       InsertTubeEnv._reset_task). The socket's walls rise 10 mm above the board around the bore, a
       collar whose outer wall a tube swept along the slot meets (its rim); the bore goes on 12 mm
       into the board. All the stand's collision geometry is class "fixture": group 3, so it
       collides and the tactile rays see it while the camera does not.
       Frames (stand body): the board's top at z = 0.030, the collar's top at z = 0.040, the bore's
       floor at z = 0.018, the top plate from z = 0.064 to 0.070 with a slot of half sizes 60 x 7 mm
       (1 mm of clearance across the 12 mm tube). The socket's origin is its bore's axis at the
       board's top; the board (half length 87 mm) covers the slot for any offset up to 27 mm. -->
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
      <geom name="stand_box" class="visual" type="box" pos="0 0 0.035" size="0.115 0.03 0.035" rgba="0.62 0.64 0.68 1"/>
      <geom name="slot_mark" class="visual" type="box" pos="0 0 0.0703" size="0.06 0.007 0.0003" rgba="0.08 0.08 0.1 1"/>
      <!-- The top plate around the slot (the first hole). -->
      <geom name="plate_yp" class="fixture" pos="0 0.0185 0.067" size="0.115 0.0115 0.003"/>
      <geom name="plate_yn" class="fixture" pos="0 -0.0185 0.067" size="0.115 0.0115 0.003"/>
      <geom name="plate_xp" class="fixture" pos="0.0875 0 0.067" size="0.0275 0.007 0.003"/>
      <geom name="plate_xn" class="fixture" pos="-0.0875 0 0.067" size="0.0275 0.007 0.003"/>
      <!-- The board with the socket (the second hole): a 12 mm board around a square bore of inner
           half width 7 mm (1 mm of clearance around the tube), a floor 12 mm down, and the collar,
           four walls 3 mm thick rising 10 mm above the board around the bore. -->
      <body name="socket" pos="0 0 0.030">
        <geom name="board_xp" class="fixture" pos="0.047 0 -0.006" size="0.040 0.025 0.006"/>
        <geom name="board_xn" class="fixture" pos="-0.047 0 -0.006" size="0.040 0.025 0.006"/>
        <geom name="board_yp" class="fixture" pos="0 0.016 -0.006" size="0.007 0.009 0.006"/>
        <geom name="board_yn" class="fixture" pos="0 -0.016 -0.006" size="0.007 0.009 0.006"/>
        <geom name="bore_floor" class="fixture" pos="0 0 -0.013" size="0.010 0.010 0.001"/>
        <geom name="wall_xp" class="fixture" pos="0.0085 0 0.005" size="0.0015 0.010 0.005"/>
        <geom name="wall_xn" class="fixture" pos="-0.0085 0 0.005" size="0.0015 0.010 0.005"/>
        <geom name="wall_yp" class="fixture" pos="0 0.0085 0.005" size="0.007 0.0015 0.005"/>
        <geom name="wall_yn" class="fixture" pos="0 -0.0085 0.005" size="0.007 0.0015 0.005"/>
      </body>
    </body>
  </worldbody>
</mujoco>
