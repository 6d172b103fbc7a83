<!-- Wipe board (v1): a whiteboard on a stand, its -x edge free, with a marker trace on top.

     The camera sees the rendered board ("board", visual, group 2), always at the prior's nominal
     height: its top 0.13 m above the table. The surface the pads actually meet is the hidden
     collision board ("surface", group 3, the same size), which WipeBoardEnv._reset_task lowers by
     the hidden drop and tilts about x (the height then changes along the trace) - a stand-in for a
     camera that cannot resolve the board's height to the millimetre (about 6 mm a pixel there).
     The tactile rays see groups 0 and 3: the pads feel the real surface.

     The trace: seven marker segments (visual, group 2, 10 mm across x, 9 mm along y, 1 mm apart)
     on the rendered top, in the body "trace" (placed at reset). A segment is erased (its alpha set
     to 0: the camera sees the white board) where the upper pad's face sweeps over it pressing the
     surface with enough normal force (WipeBoardEnv; the force is the contact sensor "wipe_force").

     The board is static (welded to the world); the stand is visual only. -->
<mujoco model="wipe_board">
  <include file="common.xml"/>
  <default>
    <!-- The board's hard coating: priority 1 sets the pads' contacts (friction 0.3, a felt on a whiteboard). -->
    <default class="surface">
      <geom group="3" friction="0.3 0.005 0.0001" priority="1" solref="0.01 1" rgba="0.95 0.95 0.95 1"/>
    </default>
    <default class="trace">
      <geom type="box" size="0.005 0.0045 0.0002" contype="0" conaffinity="0" group="2" rgba="0.1 0.15 0.6 1"/>
    </default>
  </default>
  <worldbody>
    <include file="gripper.xml"/>
    <body name="board" pos="0 0 0">
      <geom name="board" class="visual" type="box" pos="0 0 0.125" size="0.07 0.09 0.005" rgba="0.95 0.95 0.95 1"/>
      <geom name="stand" class="visual" type="box" pos="0.05 0 0.06" size="0.02 0.06 0.06" rgba="0.35 0.35 0.38 1"/>
      <body name="surface" pos="0 0 0.125">
        <geom name="surface" class="surface" type="box" size="0.07 0.09 0.005"/>
      </body>
      <body name="trace" pos="-0.04 0 0.1302">
        <geom name="trace_0" class="trace" pos="0 -0.03 0"/>
        <geom name="trace_1" class="trace" pos="0 -0.02 0"/>
        <geom name="trace_2" class="trace" pos="0 -0.01 0"/>
        <geom name="trace_3" class="trace" pos="0 0.00 0"/>
        <geom name="trace_4" class="trace" pos="0 0.01 0"/>
        <geom name="trace_5" class="trace" pos="0 0.02 0"/>
        <geom name="trace_6" class="trace" pos="0 0.03 0"/>
      </body>
    </body>
  </worldbody>
  <sensor>
    <!-- The net contact force between the upper pad and the real surface (world frame). -->
    <contact name="wipe_force" geom1="pad_left" geom2="surface" data="force" reduce="netforce" num="1"/>
  </sensor>
</mujoco>
