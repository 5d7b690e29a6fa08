<!--
  The paper's scene (Kelestemur, Long, Padir, "One-step Trajectory Planning for Autonomous Pick
  and Place Tasks"): the HSR picks an object from a table and places it on the middle of the top
  rack of a shelf within reach. Furniture sizes follow Toyota's World Robot Summit tidy-up models
  (long table 1.20 x 0.40 m, top at 0.40 m; bookshelf 0.80 x 0.28 m with boards at 0.06, 0.50,
  0.80 and 1.05 m), objects are grocery-sized boxes. Collision geometry: planes and boxes only.

  jaxplan reads two names from <custom>: `pick_object` (a body with a free joint) and
  `place_target` (a site: where the pick object's centre should rest after the place).
-->
<mujoco model="hsr_pick_place">
  <include file="../hsr/hsr.xml"/>

  <statistic center="0.5 0.4 0.6" extent="2.2"/>
  <visual>
    <global offwidth="1280" offheight="960" azimuth="-130" elevation="-25"/>
    <quality shadowsize="4096"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.55 0.5" rgb2="0.45 0.45 0.42" width="512" height="512"/>
    <material name="floor" texture="grid" texrepeat="8 8" reflectance="0.05"/>
    <material name="wood" rgba="0.62 0.45 0.3 1"/>
    <material name="shelf" rgba="0.9 0.88 0.82 1"/>
  </asset>

  <custom>
    <text name="pick_object" data="juice_box"/>
    <text name="place_target" data="place_target"/>
  </custom>

  <default>
    <default class="furniture">
      <geom type="box" contype="1" conaffinity="1" friction="0.8 0.01 0.001"/>
    </default>
    <default class="grocery">
      <geom type="box" contype="1" conaffinity="1" friction="1.0 0.01 0.001"/>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0.5 0.5 3" dir="0 0 -1" directional="true" diffuse="0.7 0.7 0.7" castshadow="true"/>
    <light name="fill" pos="-1.5 -1.5 2" dir="1 1 -1" diffuse="0.3 0.3 0.3" castshadow="false"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="floor" contype="1" conaffinity="1"/>

    <!-- long table, 1.20 (y) x 0.40 (x), top at 0.40 m -->
    <body name="table" pos="0.85 0 0">
      <geom name="table_top" class="furniture" pos="0 0 0.385" size="0.20 0.60 0.015" material="wood"/>
      <geom name="table_leg_0" class="furniture" pos="0.17 0.57 0.185" size="0.02 0.02 0.185" material="wood"/>
      <geom name="table_leg_1" class="furniture" pos="-0.17 0.57 0.185" size="0.02 0.02 0.185" material="wood"/>
      <geom name="table_leg_2" class="furniture" pos="0.17 -0.57 0.185" size="0.02 0.02 0.185" material="wood"/>
      <geom name="table_leg_3" class="furniture" pos="-0.17 -0.57 0.185" size="0.02 0.02 0.185" material="wood"/>
    </body>

    <!-- bookshelf, 0.80 (x) wide, 0.28 (y) deep, open towards -y; board tops at 0.06, 0.50, 0.80, 1.05 m -->
    <body name="shelf" pos="0.35 1.15 0">
      <geom name="shelf_board_0" class="furniture" pos="0 0 0.05" size="0.39 0.14 0.01" material="shelf"/>
      <geom name="shelf_board_1" class="furniture" pos="0 0 0.49" size="0.39 0.14 0.01" material="shelf"/>
      <geom name="shelf_board_2" class="furniture" pos="0 0 0.79" size="0.39 0.14 0.01" material="shelf"/>
      <geom name="shelf_board_3" class="furniture" pos="0 0 1.04" size="0.39 0.14 0.01" material="shelf"/>
      <geom name="shelf_top" class="furniture" pos="0 0 1.34" size="0.40 0.14 0.01" material="shelf"/>
      <geom name="shelf_side_left" class="furniture" pos="-0.395 0 0.675" size="0.005 0.14 0.675" material="shelf"/>
      <geom name="shelf_side_right" class="furniture" pos="0.395 0 0.675" size="0.005 0.14 0.675" material="shelf"/>
      <geom name="shelf_back" class="furniture" pos="0 0.135 0.675" size="0.39 0.005 0.675" material="shelf"/>
      <!-- the middle of the top rack, at the height of the pick object's centre when it stands there -->
      <!-- +x of the site: the direction the hand moves in to place (into the rack) -->
      <site name="place_target" pos="0 0 1.131" xyaxes="0 1 0 -1 0 0" size="0.01" rgba="0 0.8 0 0.6" group="2"/>
    </body>

    <!-- groceries on the table (top at 0.40): sizes of YCB-like items, boxes for collision -->
    <body name="juice_box" pos="0.78 0.05 0.48">
      <freejoint name="juice_box_joint"/>
      <geom name="juice_box" class="grocery" size="0.025 0.04 0.08" mass="0.3" rgba="0.95 0.6 0.1 1"/>
    </body>
    <body name="cracker_box" pos="0.93 -0.22 0.505">
      <freejoint name="cracker_box_joint"/>
      <geom name="cracker_box" class="grocery" size="0.03 0.08 0.105" mass="0.41" rgba="0.8 0.15 0.1 1"/>
    </body>
    <body name="soup_can" pos="0.80 0.28 0.45">
      <freejoint name="soup_can_joint"/>
      <geom name="soup_can" class="grocery" size="0.033 0.033 0.05" mass="0.35" rgba="0.85 0.85 0.9 1"/>
    </body>
    <body name="mustard_bottle" pos="0.95 0.12 0.495">
      <freejoint name="mustard_bottle_joint"/>
      <geom name="mustard_bottle" class="grocery" size="0.03 0.048 0.095" mass="0.6" rgba="0.95 0.85 0.1 1"/>
    </body>
  </worldbody>

  <keyframe>
    <!-- qpos: base_x base_y base_yaw | arm lift flex roll | wrist flex roll | hand_motor l_finger r_finger |
         torso head_pan head_tilt | four free objects (pos, quat wxyz).  Arm in Toyota's neutral pose,
         gripper open, head looking down at the table. ctrl: the 11 position actuators. -->
    <key name="start"
         qpos="0 0 0  0 0 0  -1.57 0  1.24 0.0665 0.0665  0 0 -0.6
               0.78 0.05 0.48 1 0 0 0
               0.93 -0.22 0.505 1 0 0 0
               0.80 0.28 0.45 1 0 0 0
               0.95 0.12 0.495 1 0 0 0"
         ctrl="0 0 0  0 0 0  -1.57 0  0 -0.6  1.24"/>
  </keyframe>
</mujoco>
