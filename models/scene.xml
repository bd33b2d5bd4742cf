<!--
  The full car of models/fullcar.xml on a ground plane, lit, seen from a three-quarter view: for
  MuJoCo's viewer (python -m mujoco.viewer, then drag this file in). The physics is unchanged: the
  ground has no contacts (contacts are disabled in fullcar.xml) and only marks z = 0, where the tires
  stand at rest.
-->
<mujoco model="fullcar scene">
  <include file="fullcar.xml"/>

  <visual>
    <global azimuth="135" elevation="-20"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="plane" size="5 4 0.1" rgba="0.85 0.85 0.8 1"/>
  </worldbody>
</mujoco>
