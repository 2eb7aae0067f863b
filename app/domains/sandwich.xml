<!-- Sandwich station (paper appendix A.1): storage shelf, 4-slot workspace, plate; robot arm
     on the storage side (left), the human's hand on the sandwich side (right). Item bodies are
     added by app/domains/common_scene.py; sites named *_slot*, *_base, *_hold and label_* are
     anchors. -->
<mujoco model="sandwich">
  <compiler boundmass="0.001" boundinertia="1e-6"/>  <!-- kinematic only -->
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
          rgba="0.80 0.68 0.52 1"/>

    <body name="storage" pos="-0.53 0.1 0">
      <geom name="storage_shelf" type="box" pos="0 0 0.01" size="0.3 0.22 0.01"
            rgba="0.93 0.93 0.9 1"/>
      <geom name="storage_back" type="box" pos="0 0.215 0.05" size="0.3 0.008 0.05"
            rgba="0.85 0.85 0.82 1"/>
      <site name="storage_slot0" pos="-0.21 0.15 0.02" size="0.005" group="5"/>
      <site name="label_storage" pos="0 -0.25 0.02" size="0.005" group="5"/>
    </body>

    <body name="workspace" pos="0 0.08 0">
      <geom name="workspace_mat" type="box" pos="0 0 0.002" size="0.21 0.075 0.002"
            rgba="0.42 0.5 0.62 1"/>
      <geom name="workspace_mark0" type="box" pos="-0.15 0 0.0045" size="0.046 0.046 0.0005"
            rgba="0.55 0.63 0.75 1"/>
      <geom name="workspace_mark1" type="box" pos="-0.05 0 0.0045" size="0.046 0.046 0.0005"
            rgba="0.55 0.63 0.75 1"/>
      <geom name="workspace_mark2" type="box" pos="0.05 0 0.0045" size="0.046 0.046 0.0005"
            rgba="0.55 0.63 0.75 1"/>
      <geom name="workspace_mark3" type="box" pos="0.15 0 0.0045" size="0.046 0.046 0.0005"
            rgba="0.55 0.63 0.75 1"/>
      <site name="workspace_slot0" pos="-0.15 0 0.005" size="0.005" group="5"/>
      <site name="workspace_slot1" pos="-0.05 0 0.005" size="0.005" group="5"/>
      <site name="workspace_slot2" pos="0.05 0 0.005" size="0.005" group="5"/>
      <site name="workspace_slot3" pos="0.15 0 0.005" size="0.005" group="5"/>
      <site name="label_workspace" pos="0 -0.17 0.005" size="0.005" group="5"/>
    </body>

    <body name="sandwich" pos="0.5 0.05 0">
      <geom name="sandwich_plate" type="cylinder" size="0.12 0.006" pos="0 0 0.006"
            rgba="0.98 0.98 0.98 1"/>
      <geom name="sandwich_rim" type="cylinder" size="0.13 0.003" pos="0 0 0.003"
            rgba="0.75 0.78 0.82 1"/>
      <site name="sandwich_base" pos="0 0 0.012" size="0.005" group="5"/>
      <site name="label_sandwich" pos="0 -0.17 0.01" size="0.005" group="5"/>
    </body>

    <!-- the standard arm rig (app/domains/rig.py): robot on the left, the human's arm on the right -->
    <rig robot_base="-0.66 0.42" robot_rest="-0.30 0.20" human_base="0.78 0.3" human_rest="0.22 0.16 0.3"/>
  </worldbody>
</mujoco>
