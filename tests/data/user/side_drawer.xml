<mujoco model="side_drawer">
  <!-- A small box whose drawer opens toward -y (negative slide range). -->
  <worldbody>
    <body name="box" pos="0.2 0.1 0">
      <geom type="box" size="0.25 0.01 0.2" pos="0 0.24 0.2"/>
      <geom type="box" size="0.01 0.25 0.2" pos="-0.24 0 0.2"/>
      <geom type="box" size="0.01 0.25 0.2" pos="0.24 0 0.2"/>
      <geom type="box" size="0.25 0.25 0.01" pos="0 0 0.41"/>
      <body name="tray" pos="0 -0.24 0.3">
        <joint name="tray_slide" type="slide" axis="0 1 0" range="-0.35 0"/>
        <geom name="tray_front" type="box" size="0.22 0.01 0.08" rgba="0.3 0.5 0.7 1"/>
        <geom type="box" size="0.21 0.2 0.005" pos="0 0.2 -0.07"/>
        <geom name="tray_knob" type="sphere" size="0.015" pos="0 -0.03 0"/>
      </body>
    </body>
  </worldbody>
</mujoco>
