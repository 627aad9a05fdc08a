<mujoco>
  <!-- included by cabinet.xml: file names are relative to its meshdir / texturedir -->
  <asset>
    <mesh name="bar" file="bar.obj"/>
    <texture name="wood" type="2d" file="wood.png"/>
    <material name="wood" texture="wood" rgba="1 1 1 1"/>
  </asset>
</mujoco>
