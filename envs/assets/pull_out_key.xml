<!-- Pull-out key (v1): a key sits in the keyway of a lock housing fixed on the table. It turns
     about the vertical axis (hinge "key_turn", free over [-5, 105] deg, a hard end stop at 105 deg)
     and slides up out of the keyway (slide "key_lift", 0 to 0.06 m).

     Inside the opaque housing (every geom there is hidden: group 3, never rendered):
     - the ward, two plates with a slot (the notch) between them, turned at reset to the hidden
       detent angle: a pin on the key's blade sits 5 mm under the plates and blocks the withdrawal
       everywhere except within 4 deg of the notch;
     - the detent: a spring plunger (a 2 mm ball on a radial slide, pressed with 2.4 N by a
       preloaded spring onto the key's round 11 mm collar) in the ward's body, so at the notch's angle. The collar carries
       one ridge (a 0.5 mm half-round rib) in line with the pin: turning, the ridge lifts the ball
       (resistance), passes under it at the notch (no torque) and lets it down behind (the spring
       pushes the key on: the release). The plunger's parts collide only with the collar and the
       ridge (contype/conaffinity 2), never with the housing, the ward or the gripper.
     Sensors: the ward's upward load (a touch site under the plates) and the end stop's torque
     (jointlimitfrc) decide whether the key is forced, i.e. jammed (envs/tasks/pull_out_key.py); the
     two joint equalities are inactive until then and hold the key where it jammed.

     Frames: the body "lock" stands on the table at the housing's centre, its x axis along the
     keyway (slot yaw). The key's frame is at the housing's top face; at key_turn = 0 its x axis (the
     head's long side, the pin and the ridge) is along the keyway. The ward's x axis is the notch. -->
<mujoco model="pull_out_key">
  <include file="common.xml"/>
  <default>
    <!-- The key's hard plastic head. priority 1: its parameters set the pads' contacts, so friction
         0.5 and MuJoCo's default (stiff) solref/solimp instead of the gel's soft contact; the
         sensor's indentation still comes from its material model (envs/tactile.py) driven by the
         contact force. With the gel's soft contact the pads sink 1.8 mm into the 8 mm head, squeeze
         it with only 2.6 N and the detent's torque reaches the pinch's limit. -->
    <default class="head">
      <geom rgba="0.15 0.15 0.17 1" friction="0.5 0.005 0.0001" priority="1"/>
    </default>
    <!-- The detent's parts: they touch only each other; nearly frictionless, so that the ridge's
         resistance and release are the same size. -->
    <default class="detent">
      <geom group="3" contype="2" conaffinity="2" condim="3" friction="0.05 0.005 0.0001" solref="0.004 1" solimp="0.95 0.99 0.0005"
            rgba="0.3 0.3 0.3 1"/>
    </default>
  </default>
  <worldbody>
    <include file="gripper.xml"/>
    <body name="lock" pos="0 0 0">
      <geom name="housing" type="box" pos="0 0 0.0225" size="0.025 0.025 0.0225" rgba="0.45 0.47 0.52 1"/>
      <geom name="plug" class="visual" type="cylinder" pos="0 0 0.0452" size="0.013 0.0003" rgba="0.75 0.6 0.25 1"/>
      <geom name="keyway" class="visual" type="box" pos="0 0 0.0457" size="0.0085 0.0014 0.0003" rgba="0.08 0.08 0.08 1"/>
      <geom name="index_mark" class="visual" type="box" pos="0.019 0 0.0452" size="0.003 0.0008 0.0003" rgba="0.9 0.9 0.9 1"/>
      <!-- The ward: two 4 mm plates, 2.2 mm either side of its x axis (the notch), their undersides
           5 mm above the key's pin. The pin (half width 1.5 mm, reaching 10 mm from the axis) fits
           the 4.4 mm slot within 10 sin(a) + 1.5 cos(a) < 2.2 mm, i.e. |a| < 4 deg. -->
      <body name="ward" pos="0 0 0.021">
        <geom name="ward_left" class="hidden" type="box" pos="0 0.0112 0" size="0.016 0.009 0.002" rgba="0.3 0.3 0.3 1"/>
        <geom name="ward_right" class="hidden" type="box" pos="0 -0.0112 0" size="0.016 0.009 0.002" rgba="0.3 0.3 0.3 1"/>
        <!-- Contacts under the plates (the pin pushed up against them) are measured here. -->
        <site name="ward_underside" type="box" pos="0 0 -0.002" size="0.017 0.021 0.0012" group="3"/>
        <!-- The spring plunger: the ball's centre 13 mm from the axis (on the 11 mm collar) at the
             collar's height; q > 0 moves it towards the axis. Spring 300 N/m, preloaded 2 mm:
             0.6 N on the collar, 0.75 N on the ridge's crest. -->
        <body name="plunger" pos="0.013 0 0.010">
          <joint name="plunger" type="slide" axis="-1 0 0" range="-0.002 0.0005" stiffness="300"
                 springref="0.008" damping="0.3" armature="0.002"/>
          <inertial pos="0 0 0" mass="0.002" diaginertia="1e-8 1e-8 1e-8"/>
          <geom name="plunger_ball" class="detent" type="sphere" size="0.002"/>
        </body>
      </body>
      <body name="key" pos="0 0 0.045">
        <joint name="key_lift" type="slide" axis="0 0 1" range="0 0.06" damping="0.5" armature="0.01" solreflimit="0.005 1"/>
        <joint name="key_turn" type="hinge" axis="0 0 1" range="-0.0872665 1.8325957" damping="0.0005"
               frictionloss="0.0003" armature="3e-5" solreflimit="0.005 1"/>
        <inertial pos="0 0 0.01" mass="0.02" diaginertia="3e-6 3e-6 1e-6"/>
        <!-- The head ("bow"), pinched between the pads: 10 mm wide (along the key's x), 8 mm thick,
             12 mm tall, its centre 16 mm above the housing's top: smaller than the pads' 14.3 x
             18.6 mm, so that its edges show in the tactile images. It sits on the blade with 2 mm of
             play along x and y, centred by 100 N/m springs, so that it follows the pads' lateral
             wobble instead of being dragged across them (whose friction would twist it as much as
             the detent does). -->
        <body name="head" pos="0 0 0.016">
          <joint name="head_x" type="slide" axis="1 0 0" range="-0.002 0.002" stiffness="100" damping="0.5" armature="0.002" solreflimit="0.004 1"/>
          <joint name="head_y" type="slide" axis="0 1 0" range="-0.002 0.002" stiffness="100" damping="0.5" armature="0.002" solreflimit="0.004 1"/>
          <inertial pos="0 0 0" mass="0.005" diaginertia="1e-7 1e-7 1e-7"/>
          <geom name="bow" class="head" type="box" size="0.005 0.004 0.006"/>
        </body>
        <geom name="neck" class="visual" type="box" pos="0 0 0.005" size="0.003 0.0015 0.005" rgba="0.85 0.68 0.25 1"/>
        <geom name="blade" class="visual" type="box" pos="0 0 -0.02" size="0.004 0.0012 0.02" rgba="0.85 0.68 0.25 1"/>
        <!-- The pin: radially 3-10 mm along the key's x, 4 mm tall; at key_lift = 0 its top is 5 mm
             below the ward's underside (lock z 0.014 vs 0.019: play for a hand that wobbles while
             it turns); it clears the ward's top once key_lift > 13 mm. -->
        <geom name="pin" class="hidden" type="box" pos="0.0065 0 -0.033" size="0.0035 0.0015 0.002" rgba="0.3 0.3 0.3 1"/>
        <!-- The collar the plunger rides on (a vertical capsule: round in plan), and its ridge. -->
        <geom name="collar" class="detent" type="capsule" pos="0 0 -0.014" size="0.011 0.003"/>
        <geom name="ridge" class="detent" type="capsule" fromto="0.011 0 -0.018 0.011 0 -0.010" size="0.0005"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <!-- The key runs inside the housing's volume; only the pin and the ward touch there. -->
    <exclude body1="lock" body2="key"/>
  </contact>
  <equality>
    <!-- Activated when the key jams: they hold it at the angle and the lift where it was forced. -->
    <joint name="jam_turn" joint1="key_turn" polycoef="0 0 0 0 0" active="false"/>
    <joint name="jam_lift" joint1="key_lift" polycoef="0 0 0 0 0" active="false"/>
  </equality>
  <sensor>
    <touch name="ward_load" site="ward_underside"/>
    <jointlimitfrc name="end_stop_torque" joint="key_turn"/>
  </sensor>
</mujoco>
