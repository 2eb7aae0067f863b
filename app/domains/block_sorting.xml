<!-- Block-sorting table (paper appendix A.2, Fig. 4b): five regions in a row, left / red bin /
     mid / green bin / right; the robot on the left side, the human's hand on the right. Block
     bodies are added by app/domains/common_scene.py; *_slot0, *_hold and label_* sites are
     anchors. -->
<mujoco model="block_sorting">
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
    <!-- hexagonal prism ("polygon") and trapezoidal prism ("trapezoid"), 6 cm tall/wide -->
    <mesh name="hexagon" vertex="0.034 0 -0.03  0.017 0.02944 -0.03  -0.017 0.02944 -0.03
                                 -0.034 0 -0.03  -0.017 -0.02944 -0.03  0.017 -0.02944 -0.03
                                 0.034 0 0.03  0.017 0.02944 0.03  -0.017 0.02944 0.03
                                 -0.034 0 0.03  -0.017 -0.02944 0.03  0.017 -0.02944 0.03"/>
    <mesh name="trapezoid" vertex="-0.036 -0.026 -0.026  0.036 -0.026 -0.026
                                   0.036 0.026 -0.026  -0.036 0.026 -0.026
                                   -0.013 -0.026 0.026  0.013 -0.026 0.026
                                   0.013 0.026 0.026  -0.013 0.026 0.026"/>
  </asset>
  <worldbody>
    <light name="top" directional="true" pos="0 -0.5 2" dir="0 0.3 -1" castshadow="false"
           diffuse="0.45 0.45 0.45"/>
    <camera name="front" pos="0 -1.3 1.55" xyaxes="1 0 0 0 1.55 1.6" fovy="37"/>
    <geom name="floor" type="plane" pos="0 0 -0.75" size="4 4 0.1" rgba="0.62 0.64 0.68 1"/>
    <geom name="table" type="box" pos="0 0.12 -0.025" size="0.88 0.36 0.025"
          rgba="0.80 0.68 0.52 1"/>

    <body name="left" pos="-0.64 0.08 0">
      <geom name="left_mat" type="box" pos="0 0 0.002" size="0.145 0.145 0.002"
            rgba="0.86 0.86 0.84 1"/>
      <site name="left_slot0" pos="-0.085 0.085 0.004" size="0.005" group="5"/>
      <site name="label_left" pos="0 -0.18 0.004" size="0.005" group="5"/>
    </body>
    <body name="red" pos="-0.32 0.08 0">
      <geom name="red_floor" type="box" pos="0 0 0.004" size="0.145 0.145 0.004"
            rgba="0.85 0.18 0.16 1"/>
      <geom name="red_wall_back" type="box" pos="0 0.14 0.025" size="0.145 0.006 0.025"
            rgba="0.7 0.12 0.1 1"/>
      <geom name="red_wall_front" type="box" pos="0 -0.14 0.025" size="0.145 0.006 0.025"
            rgba="0.7 0.12 0.1 1"/>
      <geom name="red_wall_left" type="box" pos="-0.14 0 0.025" size="0.006 0.145 0.025"
            rgba="0.7 0.12 0.1 1"/>
      <geom name="red_wall_right" type="box" pos="0.14 0 0.025" size="0.006 0.145 0.025"
            rgba="0.7 0.12 0.1 1"/>
      <site name="red_slot0" pos="-0.085 0.085 0.008" size="0.005" group="5"/>
      <site name="label_red" pos="0 -0.18 0.004" size="0.005" group="5"/>
    </body>
    <body name="mid" pos="0 0.08 0">
      <geom name="mid_mat" type="box" pos="0 0 0.002" size="0.145 0.145 0.002"
            rgba="0.78 0.8 0.86 1"/>
      <site name="mid_slot0" pos="-0.085 0.085 0.004" size="0.005" group="5"/>
      <site name="label_mid" pos="0 -0.18 0.004" size="0.005" group="5"/>
    </body>
    <body name="green" pos="0.32 0.08 0">
      <geom name="green_floor" type="box" pos="0 0 0.004" size="0.145 0.145 0.004"
            rgba="0.2 0.68 0.28 1"/>
      <geom name="green_wall_back" type="box" pos="0 0.14 0.025" size="0.145 0.006 0.025"
            rgba="0.12 0.52 0.2 1"/>
      <geom name="green_wall_front" type="box" pos="0 -0.14 0.025" size="0.145 0.006 0.025"
            rgba="0.12 0.52 0.2 1"/>
      <geom name="green_wall_left" type="box" pos="-0.14 0 0.025" size="0.006 0.145 0.025"
            rgba="0.12 0.52 0.2 1"/>
      <geom name="green_wall_right" type="box" pos="0.14 0 0.025" size="0.006 0.145 0.025"
            rgba="0.12 0.52 0.2 1"/>
      <site name="green_slot0" pos="-0.085 0.085 0.008" size="0.005" group="5"/>
      <site name="label_green" pos="0 -0.18 0.004" size="0.005" group="5"/>
    </body>
    <body name="right" pos="0.64 0.08 0">
      <geom name="right_mat" type="box" pos="0 0 0.002" size="0.145 0.145 0.002"
            rgba="0.86 0.86 0.84 1"/>
      <site name="right_slot0" pos="-0.085 0.085 0.004" size="0.005" group="5"/>
      <site name="label_right" pos="0 -0.18 0.004" size="0.005" group="5"/>
    </body>

    <!-- the standard arm rig (app/domains/rig.py): robot on the left, the human's arm on the right -->
    <rig robot_base="-0.86 0.44" robot_rest="-0.48 0.22" human_base="0.98 0.36" human_rest="0.5 0.23 0.3"
         robot_label="0.22 0 0.5" human_label="-0.3 -0.05 0.42" human_elbow="0.26 0.05"/>
  </worldbody>
</mujoco>
