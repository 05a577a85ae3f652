<mujoco model="calibration_board">
  <!--
    DAISS calibration plate: a chessboard of 9 x 6 squares of 25 mm (8 x 5 inner corners),
    with a 15 mm white border, on a 3 mm plate. It is what
    lerobot_daiss.sim.scene.CALIBRATION_BOARD describes (ChessboardTarget((8, 5), 0.025));
    a test checks that the two agree.

    Body "board" IS the board frame of ChessboardTarget.object_points: origin at inner corner
    (0, 0), +x along a row of inner corners (8 of them), +y along a column (5), +z INTO the
    board (OpenCV's convention: a camera viewing the printed face looks along roughly +z).
    The printed face is the plane z = 0; the board lies in z > 0.
    Square (i, j) spans x in [i, i + 1] * 25 mm, y in [j, j + 1] * 25 mm, i = -1 .. 7,
    j = -1 .. 4; it is dark iff i + j is even, so the square between inner corners (0, 0)
    and (1, 1) is dark. 8 + 5 is odd, so the pattern is not symmetric under a half turn
    and its origin can be told from an image (ChessboardTarget.detect_oriented).

    Dark squares: 1 mm boxes whose face stands 0.05 mm proud of the white plate (no depth
    fighting, and their side faces are too low to shift the corners visibly). Matte
    materials (no specular highlight), visual only (collides with nothing).
  -->
  <compiler angle="radian" autolimits="true"/>

  <asset>
    <material name="board_light" rgba="0.93 0.93 0.93 1" specular="0" shininess="0"/>
    <material name="board_dark" rgba="0.03 0.03 0.03 1" specular="0" shininess="0"/>
  </asset>

  <default>
    <default class="board">
      <geom type="box" contype="0" conaffinity="0" group="0"/>
      <default class="light">
        <geom material="board_light"/>
      </default>
      <default class="dark">
        <geom material="board_dark" size="0.0125 0.0125 0.0005"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="board" childclass="board">
      <geom name="plate" class="light" pos="0.0875 0.0500 0.00155" size="0.1275 0.0900 0.0015"/>
      <geom class="dark" pos="-0.0125 -0.0125 0.0005"/>
      <geom class="dark" pos="0.0375 -0.0125 0.0005"/>
      <geom class="dark" pos="0.0875 -0.0125 0.0005"/>
      <geom class="dark" pos="0.1375 -0.0125 0.0005"/>
      <geom class="dark" pos="0.1875 -0.0125 0.0005"/>
      <geom class="dark" pos="0.0125 0.0125 0.0005"/>
      <geom class="dark" pos="0.0625 0.0125 0.0005"/>
      <geom class="dark" pos="0.1125 0.0125 0.0005"/>
      <geom class="dark" pos="0.1625 0.0125 0.0005"/>
      <geom class="dark" pos="-0.0125 0.0375 0.0005"/>
      <geom class="dark" pos="0.0375 0.0375 0.0005"/>
      <geom class="dark" pos="0.0875 0.0375 0.0005"/>
      <geom class="dark" pos="0.1375 0.0375 0.0005"/>
      <geom class="dark" pos="0.1875 0.0375 0.0005"/>
      <geom class="dark" pos="0.0125 0.0625 0.0005"/>
      <geom class="dark" pos="0.0625 0.0625 0.0005"/>
      <geom class="dark" pos="0.1125 0.0625 0.0005"/>
      <geom class="dark" pos="0.1625 0.0625 0.0005"/>
      <geom class="dark" pos="-0.0125 0.0875 0.0005"/>
      <geom class="dark" pos="0.0375 0.0875 0.0005"/>
      <geom class="dark" pos="0.0875 0.0875 0.0005"/>
      <geom class="dark" pos="0.1375 0.0875 0.0005"/>
      <geom class="dark" pos="0.1875 0.0875 0.0005"/>
      <geom class="dark" pos="0.0125 0.1125 0.0005"/>
      <geom class="dark" pos="0.0625 0.1125 0.0005"/>
      <geom class="dark" pos="0.1125 0.1125 0.0005"/>
      <geom class="dark" pos="0.1625 0.1125 0.0005"/>
    </body>
  </worldbody>
</mujoco>
