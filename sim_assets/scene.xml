<mujoco model="daiss_scene">
  <!--
    DAISS work cell: the FR3 probe arm and the Panda needle arm across a table, a gel
    phantom between them, three cameras.

    Layout (metres, radians). The world frame IS the FR3 base frame, the common frame of
    the system (DESIGN.md): +x from the FR3 towards the phantom, +z up, z = 0 the table top.
      - FR3 base: world origin.
      - Panda base: (1, 0.4, 0), turned -140 deg about z, so that it faces the phantom
        diagonally. (Straight across, at (1, 0, 0) facing the FR3, Panda joint 6 runs into
        its upper limit when the needle points away from the base at 30-45 deg to the
        gel; from the diagonal every in-plane approach angle from 30 to 60 deg keeps
        > 0.35 rad from all joint limits.)
      - Phantom: a 120 x 100 x 70 mm gel block on the table (DaissScene can resize it);
        body "phantom" is its top-surface frame (origin at the centre of the top face at
        rest, +z up, +x along the block's length = world +x), nominally at (0.5, 0, 0.07).
    The probe's imaging plane (probe x-z) is meant to lie in the world x-z plane, and the
    needle comes in from the Panda side in that plane (in-plane insertion).

    Collision bits: 1 tissue (phantom), 2 probe, 4 needle, 8 table. Arm links collide
    with nothing.

    Timestep 1/600 s: a 15 Hz policy step is exactly 4 control ticks of 60 Hz, each
    exactly 10 physics steps.
  -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0016666666666666668" integrator="implicitfast"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <rgba haze="0.85 0.88 0.92 1"/>
  </visual>

  <asset>
    <model name="fr3" file="fr3.xml"/>
    <model name="panda" file="panda.xml"/>
    <model name="calibration_board" file="calibration_board.xml"/>
    <material name="table" rgba="0.55 0.45 0.35 1"/>
    <material name="floor" rgba="0.3 0.32 0.35 1"/>
    <material name="gel" rgba="0.8 0.55 0.5 1"/>
    <material name="target" rgba="1 0.1 0.1 1"/>
  </asset>

  <worldbody>
    <light name="ceiling" type="directional" pos="0.5 -0.3 2" dir="0 0.3 -1"
           diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1" castshadow="false"/>
    <geom name="floor" type="plane" pos="0.5 0 -0.76" size="3 3 0.1" material="floor"
          contype="0" conaffinity="0"/>
    <geom name="table" type="box" pos="0.5 0.1 -0.02" size="0.85 0.6 0.02" material="table"
          contype="8" conaffinity="0"/>

    <body name="phantom" pos="0.5 0 0.07">
      <site name="target_marker" group="5" size="0.003" material="target"/>
      <!-- The gel's give under the probe: the block rides on a vertical spring, 4 N per mm
           of indentation (MuJoCo's soft contacts are mass-normalised, so a joint spring is
           the way to get a stiffness in N/m that does not depend on the arm's pose). The
           probe-gel contact itself is stiff, and frictionless (condim 1): the coupling gel
           lubricates the face. With friction (it was 0.2, pyramidal cone) the face stuck and
           slipped as the probe swept, and since MuJoCo regularises a pyramid's edge rows by
           2 mu^2 the contact was ~12x harder than its solref: it resolved to ~1 um of
           penetration and let go for a physics step every few steps (0 N on ~10 % of
           pressed frames). The geom's priority makes its contact parameters the pair's. -->
      <body name="phantom_gel" gravcomp="1">
        <joint name="phantom_indentation" type="slide" axis="0 0 1" range="-0.01 0.01"
               stiffness="4000" damping="100"/>
        <geom name="phantom" type="box" pos="0 0 -0.035" size="0.06 0.05 0.035" material="gel"
              contype="1" conaffinity="0" priority="1" condim="1"
              solref="0.005 1"/>
      </body>
    </body>

    <attach model="fr3" body="base" prefix="fr3/"/>
    <frame name="panda_base" pos="1 0.4 0" axisangle="0 0 1 -2.443460952792061">
      <attach model="panda" body="base" prefix="panda/"/>
    </frame>

    <!-- The insertion track: parked out of the way until the needle enters the gel, then
         moved onto the needle (pose = needle body pose) and welded to it. Its slide joint
         is the only motion the tissue allows (axial, with friction and damping); the
         hinge lets the needle roll. See src/lerobot_daiss/sim/needle_tissue.py. -->
    <body name="needle_track" pos="0.5 0 -0.5" gravcomp="1">
      <!-- armature: the friction loss only saturates (acts as Coulomb friction) if the
           dof is not nearly massless. frictionloss is reset from the depth each step. -->
      <joint name="needle_track_slide" type="slide" axis="0 0 1" damping="20"
             frictionloss="0.4" armature="0.5"/>
      <joint name="needle_track_roll" type="hinge" axis="0 0 1" damping="0.01"
             armature="0.001"/>
      <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
    </body>

    <!-- Calibration plate (calibration_board.xml) lying on the table beside the phantom, on
         the side away from the Panda (world -y), clear of the probe's work on the phantom top
         and of the needle's approach from the Panda side. Both wrist cameras can see it.
         Board frame: origin at inner corner (0, 0), +x = world +x, +y = world -y, +z into
         the board (world -z); the printed face is 3.05 mm above the table. -->
    <frame name="calibration_board" pos="0.6125 -0.17 0.00305" quat="0 1 0 0">
      <attach model="calibration_board" body="board" prefix="board/"/>
    </frame>

    <camera name="overhead" pos="0.6 -0.38 0.95" fovy="55"
            xyaxes="0.9991 -0.0434 0 0.0384 0.883 0.4678"/>
  </worldbody>

  <equality>
    <weld name="needle_in_tissue" body1="needle_track" body2="panda/needle"
          relpose="0 0 0 1 0 0 0" active="false" solref="0.01 1" solimp="0.95 0.99 0.001"/>
  </equality>
</mujoco>
