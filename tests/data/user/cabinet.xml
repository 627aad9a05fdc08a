<mujoco model="cabinet">
  <!-- A cabinet with a door (mesh bar handle, textured panel) above a drawer. -->
  <compiler angle="degree" meshdir="meshes" texturedir="textures"/>
  <include file="assets.xml"/>
  <worldbody>
    <geom name="ground" type="plane" size="2 2 0.1"/>
    <body name="carcass" pos="0 0 0">
      <freejoint name="float"/>
      <geom name="back" type="box" size="0.01 0.3 0.4" pos="-0.3 0 0.4"/>
      <geom name="left" type="box" size="0.3 0.01 0.4" pos="0 -0.31 0.4"/>
      <geom name="right" type="box" size="0.3 0.01 0.4" pos="0 0.31 0.4"/>
      <geom name="top" type="box" size="0.3 0.32 0.01" pos="0 0 0.81"/>
      <geom name="bottom" type="box" size="0.3 0.32 0.01" pos="0 0 0.01"/>
      <geom name="shelf" type="box" size="0.3 0.3 0.01" pos="0 0 0.3"/>
      <body name="door" pos="0.31 -0.3 0.55">
        <joint name="door_hinge" type="hinge" axis="0 0 -1" range="0 110" damping="0.5"/>
        <geom name="panel" type="box" size="0.01 0.3 0.24" pos="0 0.3 0" material="wood"/>
        <geom name="hinge_cap" type="cylinder" size="0.01 0.02" pos="0.02 0.01 0"/>
        <geom name="door_bar" type="mesh" mesh="bar" pos="0.05 0.52 0"/>
        <geom name="post_top" type="box" size="0.02 0.006 0.006" pos="0.03 0.52 0.08"/>
        <geom name="post_bottom" type="box" size="0.02 0.006 0.006" pos="0.03 0.52 -0.08"/>
      </body>
      <body name="drawer" pos="0.31 0 0.16">
        <joint name="drawer_slide" type="slide" axis="1 0 0" range="0 0.4" damping="2"/>
        <geom name="drawer_front" type="box" size="0.01 0.29 0.12" material="wood"/>
        <geom name="drawer_bottom" type="box" size="0.27 0.28 0.005" pos="-0.28 0 -0.11"/>
        <geom name="drawer_pull" type="box" size="0.012 0.06 0.008" pos="0.025 0 0.04"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="door_hinge"/></actuator>
</mujoco>
