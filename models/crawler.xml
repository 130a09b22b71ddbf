<!--
  Planar two-link crawler (MuJoCo MJCF), after the Berkeley CS188 crawler.

  A box torso lies on the floor, free to slide forward/back (x), move up/down (z) and pitch (about y).
  An arm is hinged at the torso's front top edge and a hand at the arm's tip; one position actuator each.
  The hand tip grips (high friction) while the torso slides (low friction), so pulling with the hand
  drags the body forward.

  Units: metres, kilograms, seconds, radians for joint state (ranges below are in degrees, see compiler).
  Arm angle: 0 = horizontal forward, positive = raised.  Hand angle: relative to the arm, 0 = straight on,
  negative = folded down toward the floor.
-->
<mujoco model="crawler">
  <compiler angle="degree" inertiafromgeom="true" autolimits="true"/>

  <!-- 4 ms steps with the implicit-fast integrator: stable for these stiff position servos. -->
  <option timestep="0.004" integrator="implicitfast" gravity="0 0 -9.81"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0"/>
  </visual>

  <default>
    <default class="crawler">
      <joint damping="0.2" armature="0.005"/>
      <geom contype="1" conaffinity="1" condim="3" rgba="0.35 0.55 0.85 1"/>
      <default class="root">
        <!-- The torso's free planar motion (root_x, root_z, root_pitch): no passive damping, no armature. -->
        <joint damping="0" armature="0"/>
      </default>
      <default class="slide">
        <!-- Low friction (0.2 sliding) for the torso and arm, so the body slides when the hand pulls;
             priority 1 beats the floor's 0, so this friction is the one used in their floor contacts. -->
        <geom friction="0.2 0.005 0.0001" priority="1"/>
        <default class="limb">
          <!-- Capsules: radius 12 mm; sliding unless a subclass says otherwise. -->
          <geom type="capsule" size="0.012" rgba="0.9 0.55 0.2 1"/>
          <default class="grip">
            <!-- Grippy hand (1.5 sliding); priority 2 beats the floor and the sliding geoms. -->
            <geom friction="1.5 0.005 0.0001" priority="2"/>
          </default>
        </default>
      </default>
      <default class="servo">
        <!-- Shared servo settings: kv in N·m·s/rad, force limiting, and inheritrange="1", which sets each
             actuator's ctrlrange to its joint's compiled range (radians). kp (N·m/rad) and forcerange (N·m)
             are set on each actuator. -->
        <position kv="0.05" forcelimited="true" inheritrange="1"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.25 0.3" rgb2="0.3 0.35 0.4"
             width="256" height="256" mark="edge" markrgb="0.6 0.6 0.6"/>
    <material name="grid" texture="grid" texrepeat="40 40" reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 -1 3" dir="0 0.3 -1" directional="true" castshadow="false"/>
    <!-- Floor: friction 1.0 (sliding), priority 0. In a contact between geoms of different priority MuJoCo uses
         the higher-priority geom's friction (only with equal priorities the element-wise maximum), so every
         crawler geom (priority 1 or 2) meets the floor with its own friction; the floor's value is not used. -->
    <geom name="floor" type="plane" size="50 2 0.1" material="grid" friction="1.0 0.005 0.0001"/>

    <!-- Torso: box 0.30 x 0.16 x 0.08 m (full sizes), 1 kg; its centre starts 0.04 m above the floor. -->
    <body name="torso" pos="0 0 0.04" childclass="crawler">
      <camera name="track" mode="trackcom" pos="0.1 -0.9 0.25" xyaxes="1 0 0 0 0.25 1"/>
      <joint name="root_x" class="root" type="slide" axis="1 0 0"/>
      <joint name="root_z" class="root" type="slide" axis="0 0 1"/>
      <joint name="root_pitch" class="root" type="hinge" axis="0 1 0"/>
      <!-- Low torso friction (class slide) so the body slides when the hand pulls. -->
      <geom name="torso" class="slide" type="box" size="0.15 0.08 0.04" mass="1.0"/>

      <!-- Arm: hinged at the front top edge; capsule 0.14 m long, 0.1 kg. Range in degrees. -->
      <body name="arm" pos="0.15 0 0.04">
        <joint name="arm" type="hinge" axis="0 -1 0" range="-60 60"/>
        <geom name="arm" class="limb" fromto="0 0 0 0.14 0 0" mass="0.1"/>

        <!-- Hand: hinged at the arm's tip; capsule 0.12 m long, 0.05 kg, grippy tip (friction 1.5). -->
        <body name="hand" pos="0.14 0 0">
          <joint name="hand" type="hinge" axis="0 -1 0" range="-160 10"/>
          <geom name="hand" class="grip" fromto="0 0 0 0.12 0 0" mass="0.05" rgba="0.85 0.3 0.25 1"/>
          <site name="hand_tip" pos="0.12 0 0" size="0.005"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Position servos; ctrlrange = joint range via the servo class's inheritrange. -->
    <position name="arm" class="servo" joint="arm" kp="8" forcerange="-3 3"/>
    <position name="hand" class="servo" joint="hand" kp="5" forcerange="-2 2"/>
  </actuator>
</mujoco>
