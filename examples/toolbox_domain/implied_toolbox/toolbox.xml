<!-- Toolbox packing: the robot's workbench (left), the shared hand-over tray (middle), the
     toolbox (right). No arm bodies: the platform inserts the standard rig at <rig .../>.
     Sites named *_slot*, label_* and the rig's *_hold are anchors for the layout. -->
<mujoco model="toolbox">
  <compiler boundmass="0.001" boundinertia="1e-6"/>
  <statistic extent="2" center="0 0 0"/>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="0" offsamples="0" numslices="20" numstacks="8" numquads="1"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.45 0.45 0.45" specular="0 0 0"/>
    <map znear="0.01"/>
  </visual>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.93 0.95 0.98" rgb2="0.75 0.8 0.87"
             width="64" height="64"/>
  </asset>
  <worldbody>
    <light name="top" directional="true" pos="0 -0.5 2" dir="0 0.3 -1" castshadow="false"
           diffuse="0.45 0.45 0.45"/>
    <camera name="front" pos="0 -1.3 1.55" xyaxes="1 0 0 0 1.55 1.6" fovy="37"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="4 4 0.1" rgba="0.62 0.64 0.68 1"/>
    <geom name="table" type="box" pos="0 0.12 -0.025" size="0.88 0.36 0.025"
          rgba="0.55 0.6 0.55 1"/>

    <body name="bench" pos="-0.5 0.08 0">
      <geom name="bench_top" type="box" pos="0 0 0.01" size="0.24 0.16 0.01"
            rgba="0.72 0.55 0.36 1"/>
      <site name="bench_slot0" pos="-0.16 0.08 0.02" size="0.005" group="5"/>
      <site name="label_bench" pos="0 -0.2 0.02" size="0.005" group="5"/>
    </body>

    <body name="tray" pos="0 0.08 0">
      <geom name="tray_floor" type="box" pos="0 0 0.003" size="0.17 0.07 0.003"
            rgba="0.3 0.35 0.42 1"/>
      <site name="tray_slot0" pos="-0.11 0 0.006" size="0.005" group="5"/>
      <site name="tray_slot1" pos="0 0 0.006" size="0.005" group="5"/>
      <site name="tray_slot2" pos="0.11 0 0.006" size="0.005" group="5"/>
      <site name="label_tray" pos="0 -0.16 0.006" size="0.005" group="5"/>
    </body>

    <body name="toolbox" pos="0.5 0.06 0">
      <geom name="toolbox_floor" type="box" pos="0 0 0.004" size="0.17 0.1 0.004"
            rgba="0.85 0.15 0.12 1"/>
      <geom name="toolbox_back" type="box" pos="0 0.105 0.012" size="0.175 0.005 0.012"
            rgba="0.7 0.1 0.08 1"/>
      <geom name="toolbox_front" type="box" pos="0 -0.105 0.012" size="0.175 0.005 0.012"
            rgba="0.7 0.1 0.08 1"/>
      <geom name="toolbox_left" type="box" pos="-0.175 0 0.012" size="0.005 0.1 0.012"
            rgba="0.7 0.1 0.08 1"/>
      <geom name="toolbox_right" type="box" pos="0.175 0 0.012" size="0.005 0.1 0.012"
            rgba="0.7 0.1 0.08 1"/>
      <site name="toolbox_slot0" pos="-0.11 0.045 0.008" size="0.005" group="5"/>
      <site name="label_toolbox" pos="0 -0.18 0.01" size="0.005" group="5"/>
    </body>

    <!-- the standard arm rig (app/domains/rig.py) -->
    <rig robot_base="-0.66 0.42" robot_rest="-0.30 0.20" human_base="0.78 0.3"
         human_rest="0.22 0.16 0.3"/>
  </worldbody>
</mujoco>
