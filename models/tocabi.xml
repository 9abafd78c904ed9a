<!-- TOCABI for pushlab: written by models/generate_tocabi.py from models/tocabi_facts.json. Do not edit by hand. -->
<mujoco model="tocabi">
  <compiler angle="radian" autolimits="true" />
  <option timestep="0.0005" integrator="Euler" solver="Newton" iterations="50" tolerance="1e-5" jacobian="dense" cone="elliptic">
    <flag eulerdamp="disable" />
  </option>
  <default>
    <default class="tocabi">
      <joint limited="true" />
      <motor ctrllimited="true" />
      <default class="body">
        <geom contype="2" conaffinity="1" group="1" density="0" />
      </default>
      <default class="sole">
        <geom contype="2" conaffinity="1" group="1" density="0" friction="1 0.005 0.0001" />
      </default>
    </default>
  </default>
  <worldbody>
    <body name="pelvis" pos="0 0 0.928532" childclass="tocabi">
      <inertial pos="0.07809 0 0.03985" mass="12.19525" fullinertia="0.101833182 0.072400662 0.144478157 -7.0812e-05 -0.003831096 7.9272e-05" />
      <freejoint name="root" />
      <geom type="cylinder" size="0.045 0.044" rgba="0.35 0.38 0.45 1" pos="0.11 0 0.039" name="pelvis_geom0" class="body" />
      <geom type="cylinder" size="0.045 0.055" rgba="0.35 0.38 0.45 1" pos="0.11 0.1025 0.05" name="pelvis_geom1" class="body" />
      <geom type="cylinder" size="0.045 0.055" rgba="0.35 0.38 0.45 1" pos="0.11 -0.1025 0.05" name="pelvis_geom2" class="body" />
      <geom type="box" size="0.12 0.1525 0.025" rgba="0.35 0.38 0.45 1" pos="0.052 0 0.02" name="pelvis_geom3" class="body" />
      <site name="imu" size="0.01" />
      <body name="l_hip_yaw_link" pos="0.11 0.1025 -0.1025">
        <inertial pos="-0.06477 0 0.05149" mass="2.679" fullinertia="0.01821 0.03121 0.03121 -1.676e-07 -0.0007745 -4.53e-09" />
        <joint name="l_hip_yaw" axis="0 0 1.0" range="-3.14 3.14" damping="0.0248" frictionloss="9.9" armature="0.26159" />
        <geom type="cylinder" size="0.045 0.04" rgba="0.80 0.82 0.86 1" pos="-0.1 0 0" quat="0.707107 0 0.707107 0" name="l_hip_yaw_link_geom0" class="body" />
        <geom type="box" size="0.077 0.05 0.01" rgba="0.80 0.82 0.86 1" pos="-0.016 0 0.085" name="l_hip_yaw_link_geom1" class="body" />
        <geom type="box" size="0.006 0.036 0.0475" rgba="0.80 0.82 0.86 1" pos="0.055 0 0.0475" name="l_hip_yaw_link_geom2" class="body" />
        <geom type="box" size="0.006 0.036 0.0475" rgba="0.80 0.82 0.86 1" pos="-0.087 0 0.0475" name="l_hip_yaw_link_geom3" class="body" />
        <body name="l_hip_roll_link" pos="0 0 0">
          <inertial pos="-0.04801 0.0022 2e-05" mass="2.67" fullinertia="0.009161 0.009161 0.00876 1.725e-08 -3.236e-06 -4.778e-06" />
          <joint name="l_hip_roll" axis="1.0 0 0" range="-3.14 3.14" damping="0.0248" frictionloss="9.9" armature="0.346139" />
          <geom type="box" size="0.05225 0.03 0.0475" rgba="0.80 0.82 0.86 1" pos="-0.0045 0 0" name="l_hip_roll_link_geom0" class="body" />
          <body name="l_thigh" pos="0 0 0">
            <inertial pos="-0.00042 0.00032 -0.18904" mass="5.366" fullinertia="0.2987 0.2987 0.00982 -4.284e-05 -0.000196 0.002406" />
            <joint name="l_hip_pitch" axis="0 1.0 0" range="-3.14 3.14" damping="0.0248" frictionloss="9.9" armature="0.4101" />
            <geom type="cylinder" size="0.049 0.038815" rgba="0.80 0.82 0.86 1" pos="0 0 -0.35" quat="0.707107 0.707107 0 0" name="l_thigh_geom0" class="body" />
            <geom type="cylinder" size="0.06 0.10875" rgba="0.80 0.82 0.86 1" pos="0 0 -0.1923" name="l_thigh_geom1" class="body" />
            <body name="l_shank" pos="0 0 -0.35">
              <inertial pos="0.00429 -0.00214 -0.1428" mass="3.883" fullinertia="0.1506 0.1506 0.007451 -2.887e-05 -0.002607 -0.001486" />
              <joint name="l_knee" axis="0 1.0 0" range="-3.14 3.14" damping="0.0248" frictionloss="9.9" armature="0.4082" />
              <geom type="cylinder" size="0.06 0.1" rgba="0.80 0.82 0.86 1" pos="0 0 -0.175" name="l_shank_geom0" class="body" />
              <body name="l_ankle_pitch_link" pos="0 0 -0.35">
                <inertial pos="-0.00419 0.0018 -0.0003" mass="2.51" fullinertia="0.002857 0.003345 0.003345 -1.422e-07 2.222e-06 4.611e-06" />
                <joint name="l_ankle_pitch" axis="0 1.0 0" range="-3.14 3.14" damping="0.0248" frictionloss="9.9" armature="0.410155" />
                <geom type="box" size="0.05225 0.03 0.0475" rgba="0.80 0.82 0.86 1" pos="-0.0045 0 0" name="l_ankle_pitch_link_geom0" class="body" />
                <body name="l_ankle_roll_link" pos="0 0 0">
                  <inertial pos="-0.05196 5e-05 -0.0219" mass="1.26426" fullinertia="0.008575514 0.006211405 0.008575514 1.5176e-08 -0.001095976 -5.435e-08" />
                  <joint name="l_ankle_roll" axis="1.0 0 0" range="-3.14 3.14" damping="0.0161" frictionloss="22.0" armature="0.410121486" />
                  <geom type="cylinder" size="0.045 0.03125" rgba="0.80 0.82 0.86 1" pos="-0.08875 0 0" quat="0.707107 0 -0.707107 0" name="l_ankle_roll_link_geom0" class="body" />
                  <body name="l_foot" pos="0 0 0">
                    <inertial pos="0.0162 8e-05 -0.1209" mass="2.326" fullinertia="0.003386409 0.012600125 0.014296 1.1237e-05 -0.000526477 -1.976e-06" />
                    <geom type="box" size="0.15 0.065 0.0135" rgba="0.20 0.22 0.26 1" pos="0.03 0 -0.145" name="l_sole" class="sole" />
                    <geom type="cylinder" size="0.045 0.03125" rgba="0.20 0.22 0.26 1" pos="-0.08875 0 0" quat="0.707107 0 -0.707107 0" name="l_foot_geom1" class="body" />
                    <site name="l_foot_ft" size="0.01" pos="0 0 -0.09" />
                    <site name="l_sole_site" pos="0.03 0 -0.1585" />
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="r_hip_yaw_link" pos="0.11 -0.1025 -0.1025">
        <inertial pos="-0.06477 0 0.05149" mass="2.679" fullinertia="0.01821 0.03121 0.03121 -1.676e-07 -0.0007745 -4.53e-09" />
        <joint name="r_hip_yaw" axis="0 0 1.0" range="-3.14 3.14" damping="0.0248" frictionloss="9.9" armature="0.26159" />
        <geom type="cylinder" size="0.045 0.04" rgba="0.80 0.82 0.86 1" pos="-0.1 0 0" quat="0.707107 0 0.707107 0" name="r_hip_yaw_link_geom0" class="body" />
        <geom type="box" size="0.077 0.05 0.01" rgba="0.80 0.82 0.86 1" pos="-0.016 0 0.085" name="r_hip_yaw_link_geom1" class="body" />
        <geom type="box" size="0.006 0.036 0.0475" rgba="0.80 0.82 0.86 1" pos="0.055 0 0.0475" name="r_hip_yaw_link_geom2" class="body" />
        <geom type="box" size="0.006 0.036 0.0475" rgba="0.80 0.82 0.86 1" pos="-0.087 0 0.0475" name="r_hip_yaw_link_geom3" class="body" />
        <body name="r_hip_roll_link" pos="0 0 0">
          <inertial pos="-0.04801 -0.0022 2e-05" mass="2.67" fullinertia="0.009161 0.009161 0.00876 1.725e-08 -3.236e-06 -4.778e-06" />
          <joint name="r_hip_roll" axis="1.0 0 0" range="-3.14 3.14" damping="0.0248" frictionloss="9.9" armature="0.346139" />
          <geom type="box" size="0.05225 0.03 0.0475" rgba="0.80 0.82 0.86 1" pos="-0.0045 0 0" name="r_hip_roll_link_geom0" class="body" />
          <body name="r_thigh" pos="0 0 0">
            <inertial pos="-0.00042 -0.00032 -0.18904" mass="5.366" fullinertia="0.2987 0.2987 0.00982 -4.284e-05 -0.000196 0.002406" />
            <joint name="r_hip_pitch" axis="0 1.0 0" range="-3.14 3.14" damping="0.0248" frictionloss="9.9" armature="0.4101" />
            <geom type="cylinder" size="0.049 0.038815" rgba="0.80 0.82 0.86 1" pos="0 0 -0.35" quat="0.707107 0.707107 0 0" name="r_thigh_geom0" class="body" />
            <geom type="cylinder" size="0.06 0.10875" rgba="0.80 0.82 0.86 1" pos="0 0 -0.1923" name="r_thigh_geom1" class="body" />
            <body name="r_shank" pos="0 0 -0.35">
              <inertial pos="0.00429 0.00214 -0.1428" mass="3.883" fullinertia="0.1506 0.1506 0.007451 -2.887e-05 -0.002607 -0.001486" />
              <joint name="r_knee" axis="0 1.0 0" range="-3.14 3.14" damping="0.0248" frictionloss="9.9" armature="0.4082" />
              <geom type="cylinder" size="0.06 0.1" rgba="0.80 0.82 0.86 1" pos="0 0 -0.175" name="r_shank_geom0" class="body" />
              <body name="r_ankle_pitch_link" pos="0 0 -0.35">
                <inertial pos="-0.00419 -0.0018 -0.0003" mass="2.51" fullinertia="0.002857 0.003345 0.003345 -1.422e-07 2.222e-06 4.611e-06" />
                <joint name="r_ankle_pitch" axis="0 1.0 0" range="-3.14 3.14" damping="0.0248" frictionloss="9.9" armature="0.410155" />
                <geom type="box" size="0.05225 0.03 0.0475" rgba="0.80 0.82 0.86 1" pos="-0.0045 0 0" name="r_ankle_pitch_link_geom0" class="body" />
                <body name="r_ankle_roll_link" pos="0 0 0">
                  <inertial pos="-0.05196 5e-05 -0.0219" mass="1.26426" fullinertia="0.008575514 0.006211405 0.008575514 1.5176e-08 -0.001095976 -5.435e-08" />
                  <joint name="r_ankle_roll" axis="1.0 0 0" range="-3.14 3.14" damping="0.0161" frictionloss="22.0" armature="0.410121486" />
                  <geom type="cylinder" size="0.045 0.03125" rgba="0.80 0.82 0.86 1" pos="-0.08875 0 0" quat="0.707107 0 -0.707107 0" name="r_ankle_roll_link_geom0" class="body" />
                  <body name="r_foot" pos="0 0 0">
                    <inertial pos="0.0162 8e-05 -0.1209" mass="2.326" fullinertia="0.003386409 0.012600125 0.014296 1.1237e-05 -0.000526477 -1.976e-06" />
                    <geom type="box" size="0.15 0.065 0.0135" rgba="0.20 0.22 0.26 1" pos="0.03 0 -0.145" name="r_sole" class="sole" />
                    <geom type="cylinder" size="0.045 0.03125" rgba="0.20 0.22 0.26 1" pos="-0.08875 0 0" quat="0.707107 0 -0.707107 0" name="r_foot_geom1" class="body" />
                    <site name="r_foot_ft" size="0.01" pos="0 0 -0.09" />
                    <site name="r_sole_site" pos="0.03 0 -0.1585" />
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="waist_yaw_link" pos="0.11 0 0.1979">
        <inertial pos="0 0 -0.03647" mass="0.89722" fullinertia="0.003744227 0.002030963 0.003744227 -2.3489e-05 3.7149e-05 -0.00042489" />
        <joint name="waist_yaw" axis="0 0 1.0" range="-2.094 2.094" damping="0.0417" frictionloss="14.0" armature="1.003979516" />
        <geom type="cylinder" size="0.05 0.01" rgba="0.82 0.84 0.88 1" pos="0 0 -0.096" name="waist_yaw_link_geom0" class="body" />
        <geom type="box" size="0.047 0.065 0.005" rgba="0.82 0.84 0.88 1" pos="0 0 -0.081" name="waist_yaw_link_geom1" class="body" />
        <geom type="box" size="0.047 0.005 0.0455" rgba="0.82 0.84 0.88 1" pos="0 0.06 -0.0405" name="waist_yaw_link_geom2" class="body" />
        <geom type="box" size="0.047 0.005 0.0455" rgba="0.82 0.84 0.88 1" pos="0 -0.06 -0.0405" name="waist_yaw_link_geom3" class="body" />
        <body name="waist_pitch_link" pos="0 0 0">
          <inertial pos="-0.00029 0 0" mass="3.752" fullinertia="0.006020606 0.007561688 0.007561688 1.1504e-05 -5.3e-08 1.147e-06" />
          <joint name="waist_pitch" axis="0 1.0 0" range="-2.094 2.094" damping="0.0417" frictionloss="14.0" armature="1.004146873" />
          <geom type="cylinder" size="0.055 0.05" rgba="0.82 0.84 0.88 1" quat="0.707107 0.707107 0 0" name="waist_pitch_link_geom0" class="body" />
          <geom type="box" size="0.05 0.05 0.03" rgba="0.82 0.84 0.88 1" pos="0.02 0 0" name="waist_pitch_link_geom1" class="body" />
          <geom type="box" size="0.045 0.05 0.0455" rgba="0.82 0.84 0.88 1" pos="-0.02 0 0" name="waist_pitch_link_geom2" class="body" />
          <body name="torso" pos="0 0 0">
            <inertial pos="-0.07294 0 0.16798" mass="18.1338" fullinertia="0.563198 0.563198 0.5631980000000001 -4.362194507196026e-21 -2.3434012569548157e-18 1.935141923418958e-20" />
            <joint name="waist_roll" axis="-1.0 0 0" range="-2.094 2.094" damping="0.0417" frictionloss="14.0" armature="0" />
            <geom type="box" size="0.105 0.11 0.05" rgba="0.82 0.84 0.88 1" pos="-0.03 0 0.2" name="torso_geom0" class="body" />
            <geom type="box" size="0.105 0.055 0.035" rgba="0.82 0.84 0.88 1" pos="-0.03 0 0.115" name="torso_geom1" class="body" />
            <geom type="box" size="0.105 0.07 0.03" rgba="0.82 0.84 0.88 1" pos="-0.03 0 0.28" name="torso_geom2" class="body" />
            <geom type="box" size="0.06 0.035 0.07" rgba="0.82 0.84 0.88 1" pos="-0.08 0 0.32" name="torso_geom3" class="body" />
            <geom type="cylinder" size="0.04 0.035" rgba="0.82 0.84 0.88 1" pos="0.023 0.154 0.185" name="torso_geom4" class="body" />
            <geom type="cylinder" size="0.04 0.035" rgba="0.82 0.84 0.88 1" pos="0.023 -0.154 0.185" name="torso_geom5" class="body" />
            <body name="l_shoulder1_link" pos="0.023 0.154 0.2275">
              <inertial pos="-3e-05 0.00397 0.06029" mass="1.6762" fullinertia="0.001925606 0.001936576 0.001936576 1.433e-06 2.313e-06 7.8962e-05" />
              <joint name="l_shoulder1" axis="0 0 1.0" range="-2.09 1.54" damping="0.0148" frictionloss="6.5" armature="0.183393522" />
              <geom type="cylinder" size="0.04 0.055" rgba="0.75 0.77 0.82 1" pos="0 0 0.05" name="l_shoulder1_link_geom0" class="body" />
              <body name="l_shoulder2_link" pos="0 0.0341 0.065">
                <inertial pos="0.00107 0.0491 -1e-05" mass="0.4016" fullinertia="0.000989903 0.001067575 0.001067575 2.8237e-05 -4.65e-07 1.33e-07" />
                <joint name="l_shoulder2" axis="0 1.0 0" range="-3.14159 3.14159" damping="0.0148" frictionloss="6.5" armature="0.183208278" />
                <geom type="cylinder" size="0.04 0.025" rgba="0.75 0.77 0.82 1" pos="0 0.04 0" quat="0.707107 0.707107 0 0" name="l_shoulder2_link_geom0" class="body" />
                <body name="l_upper_arm" pos="0 0.115 0">
                  <inertial pos="0.00262 0.04826 0.00023" mass="2.90141" fullinertia="0.008296854 0.002493784 0.008296854 -0.000365084 -2.746e-06 -2.3821e-05" />
                  <joint name="l_shoulder3" axis="-1.0 0 0" range="-1.9199 1.9199" damping="0.0148" frictionloss="6.5" armature="0.183796305" />
                  <geom type="cylinder" size="0.04 0.06" rgba="0.75 0.77 0.82 1" pos="0 0.06 0" quat="0.707107 0.707107 0 0" name="l_upper_arm_geom0" class="body" />
                  <body name="l_arm_link" pos="0 0.1281 0">
                    <inertial pos="-0.01896 0.11642 -0.0119" mass="0.58517" fullinertia="0.002878609 0.003117058 0.003117058 0.000302586 -3.6001e-05 0.000398377" />
                    <joint name="l_arm" axis="0 1.0 0" range="-3.14159 3.14159" damping="0.0148" frictionloss="6.5" armature="0.181264865" />
                    <geom type="cylinder" size="0.04 0.08" rgba="0.75 0.77 0.82 1" pos="0 0.08 0" quat="0.707107 0.707107 0 0" name="l_arm_link_geom0" class="body" />
                    <body name="l_elbow_link" pos="0 0.207 -0.0325">
                      <inertial pos="-0.00136 0.05256 0.01764" mass="2.06511" fullinertia="0.005958821 0.001895543 0.005958821 0.000151764 5.5158e-05 0.001530917" />
                      <joint name="l_elbow" axis="1.0 0 0" range="-3.14159 2.8" damping="0.0047" frictionloss="3.7" armature="0.049906645" />
                      <geom type="cylinder" size="0.04 0.04" rgba="0.75 0.77 0.82 1" pos="0 0.08 0.0325" quat="0.707107 0.707107 0 0" name="l_elbow_link_geom0" class="body" />
                      <geom type="cylinder" size="0.04 0.04" rgba="0.75 0.77 0.82 1" quat="0.707107 0 0.707107 0" name="l_elbow_link_geom1" class="body" />
                      <body name="l_forearm" pos="0 0.1244 0.0325">
                        <inertial pos="-0.01426 0.0767 0.00033" mass="0.35234" fullinertia="0.001053636 0.001266418 0.001266418 8.4568e-05 2.2117e-05 1.9539e-05" />
                        <joint name="l_forearm" axis="0 1.0 0" range="-3.14159 3.14159" damping="0.0047" frictionloss="3.7" armature="0.048623061" />
                        <geom type="cylinder" size="0.04 0.05" rgba="0.75 0.77 0.82 1" pos="0 0.05 0" quat="0.707107 0.707107 0 0" name="l_forearm_geom0" class="body" />
                        <geom type="cylinder" size="0.025 0.04" rgba="0.75 0.77 0.82 1" pos="0 0.1451 0" quat="0.707107 0 0.707107 0" name="l_forearm_geom1" class="body" />
                        <body name="l_wrist1_link" pos="0 0.1451 0">
                          <inertial pos="-0.00158 0.02153 3e-05" mass="0.70923" fullinertia="0.000683187 0.000396376 0.000683187 2.4218e-05 -2.63e-07 6.88e-07" />
                          <joint name="l_wrist1" axis="1.0 0 0" range="-3.14159 3.14159" damping="0.0029" frictionloss="1.5" armature="0.01452201" />
                          <geom type="cylinder" size="0.02 0.03" rgba="0.75 0.77 0.82 1" pos="0 0.046 0" name="l_wrist1_link_geom0" class="body" />
                          <body name="l_hand" pos="0 0.046 0" quat="0 0 -0.707107 0.707107">
                            <inertial pos="0.00063 0.0636 0.00178" mass="0.1" fullinertia="0.00086545 0.000696917 0.00086545 0 0 0" />
                            <joint name="l_wrist2" axis="0 1.0 0" range="-2.094 2.094" damping="0.0029" frictionloss="1.5" armature="0.014512373" />
                            <geom type="box" size="0.03 0.03 0.01" rgba="0.75 0.77 0.82 1" pos="0 0 -0.025" name="l_hand_geom0" class="body" />
                            <site name="l_hand_ft" size="0.01" pos="0 0 -0.035" />
                          </body>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
            <body name="neck_link" pos="-0.036 0 0.3795">
              <inertial pos="0 0 -0.0023" mass="0.248" fullinertia="5.8259e-05 3.6489e-05 5.8237e-05 -7.6e-08 2.68e-07 -1.002e-06" />
              <joint name="neck_yaw" axis="0 0 1.0" range="-1.54 1.54" damping="0.0029" frictionloss="1.5" armature="0" />
              <body name="head" pos="0 0 0.0275">
                <inertial pos="0.037 0 0.071" mass="1.417" fullinertia="0.0079 0.012 0.01 0 0.0025 0" />
                <joint name="head_pitch" axis="0 1.0 0" range="-1.54 1.54" damping="0.0029" frictionloss="1.5" armature="0" />
                <geom type="box" size="0.08 0.06 0.086" rgba="0.30 0.33 0.40 1" pos="0.02 0 0.14" name="head_geom0" class="body" />
              </body>
            </body>
            <body name="r_shoulder1_link" pos="0.023 -0.154 0.2275">
              <inertial pos="-3e-05 -0.00397 0.06029" mass="1.6762" fullinertia="0.001925606 0.001936576 0.001936576 -1.433e-06 2.313e-06 -7.8962e-05" />
              <joint name="r_shoulder1" axis="0 0 1.0" range="-1.54 2.09" damping="0.0148" frictionloss="6.5" armature="0.183393522" />
              <geom type="cylinder" size="0.04 0.055" rgba="0.75 0.77 0.82 1" pos="0 0 0.05" name="r_shoulder1_link_geom0" class="body" />
              <body name="r_shoulder2_link" pos="0 -0.0341 0.065">
                <inertial pos="0.00107 -0.0491 -1e-05" mass="0.4016" fullinertia="0.000989903 0.001067575 0.001067575 -2.8237e-05 -4.65e-07 -1.33e-07" />
                <joint name="r_shoulder2" axis="0 -1.0 0" range="-3.14159 3.14159" damping="0.0148" frictionloss="6.5" armature="0.183208278" />
                <geom type="cylinder" size="0.04 0.025" rgba="0.75 0.77 0.82 1" pos="0 -0.04 0" quat="0.707107 0.707107 0 0" name="r_shoulder2_link_geom0" class="body" />
                <body name="r_upper_arm" pos="0 -0.115 0">
                  <inertial pos="0.00262 -0.04826 0.00023" mass="2.90141" fullinertia="0.008296854 0.002493784 0.008296854 0.000365084 -2.746e-06 2.3821e-05" />
                  <joint name="r_shoulder3" axis="-1.0 0 0" range="-1.9199 1.9199" damping="0.0148" frictionloss="6.5" armature="0.183796305" />
                  <geom type="cylinder" size="0.04 0.06" rgba="0.75 0.77 0.82 1" pos="0 -0.06 0" quat="0.707107 0.707107 0 0" name="r_upper_arm_geom0" class="body" />
                  <body name="r_arm_link" pos="0 -0.1281 0">
                    <inertial pos="-0.01896 -0.11642 -0.0119" mass="0.58517" fullinertia="0.002878609 0.003117058 0.003117058 -0.000302586 -3.6001e-05 -0.000398377" />
                    <joint name="r_arm" axis="0 -1.0 0" range="-3.14159 3.14159" damping="0.0148" frictionloss="6.5" armature="0.181264865" />
                    <geom type="cylinder" size="0.04 0.08" rgba="0.75 0.77 0.82 1" pos="0 -0.08 0" quat="0.707107 0.707107 0 0" name="r_arm_link_geom0" class="body" />
                    <body name="r_elbow_link" pos="0 -0.207 -0.0325">
                      <inertial pos="-0.00136 -0.05256 0.01764" mass="2.06511" fullinertia="0.005958821 0.001895543 0.005958821 -0.000151764 5.5158e-05 -0.001530917" />
                      <joint name="r_elbow" axis="1.0 0 0" range="-2.967 3.14159" damping="0.0047" frictionloss="3.7" armature="0.049906645" />
                      <geom type="cylinder" size="0.04 0.04" rgba="0.75 0.77 0.82 1" pos="0 -0.08 0.0325" quat="0.707107 0.707107 0 0" name="r_elbow_link_geom0" class="body" />
                      <geom type="cylinder" size="0.04 0.04" rgba="0.75 0.77 0.82 1" quat="0.707107 0 0.707107 0" name="r_elbow_link_geom1" class="body" />
                      <body name="r_forearm" pos="0 -0.1244 0.0325">
                        <inertial pos="-0.01426 -0.0767 0.00033" mass="0.35234" fullinertia="0.001053636 0.001266418 0.001266418 -8.4568e-05 2.2117e-05 -1.9539e-05" />
                        <joint name="r_forearm" axis="0 -1.0 0" range="-3.14159 3.14159" damping="0.0047" frictionloss="3.7" armature="0.048623061" />
                        <geom type="cylinder" size="0.04 0.05" rgba="0.75 0.77 0.82 1" pos="0 -0.05 0" quat="0.707107 0.707107 0 0" name="r_forearm_geom0" class="body" />
                        <geom type="cylinder" size="0.025 0.04" rgba="0.75 0.77 0.82 1" pos="0 -0.1451 0" quat="0.707107 0 0.707107 0" name="r_forearm_geom1" class="body" />
                        <body name="r_wrist1_link" pos="0 -0.1451 0">
                          <inertial pos="-0.00158 -0.02153 3e-05" mass="0.70923" fullinertia="0.000683187 0.000396376 0.000683187 -2.4218e-05 -2.63e-07 -6.88e-07" />
                          <joint name="r_wrist1" axis="1.0 0 0" range="-3.14159 3.14159" damping="0.0029" frictionloss="1.5" armature="0.01452201" />
                          <geom type="cylinder" size="0.02 0.03" rgba="0.75 0.77 0.82 1" pos="0 -0.046 0" name="r_wrist1_link_geom0" class="body" />
                          <body name="r_hand" pos="0 -0.046 0" quat="0 0 0.707107 0.707107">
                            <inertial pos="0.00063 -0.0636 0.00178" mass="0.1" fullinertia="0.00086545 0.000696917 0.00086545 0 0 0" />
                            <joint name="r_wrist2" axis="0 -1.0 0" range="-2.094 2.094" damping="0.0029" frictionloss="1.5" armature="0.014512373" />
                            <geom type="box" size="0.03 0.03 0.01" rgba="0.75 0.77 0.82 1" pos="0 0 -0.025" name="r_hand_geom0" class="body" />
                            <site name="r_hand_ft" size="0.01" pos="0 0 -0.035" />
                          </body>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="l_hip_yaw" joint="l_hip_yaw" ctrlrange="-333.0 333.0" />
    <motor name="l_hip_roll" joint="l_hip_roll" ctrlrange="-232.0 232.0" />
    <motor name="l_hip_pitch" joint="l_hip_pitch" ctrlrange="-263.0 263.0" />
    <motor name="l_knee" joint="l_knee" ctrlrange="-289.0 289.0" />
    <motor name="l_ankle_pitch" joint="l_ankle_pitch" ctrlrange="-222.0 222.0" />
    <motor name="l_ankle_roll" joint="l_ankle_roll" ctrlrange="-166.0 166.0" />
    <motor name="r_hip_yaw" joint="r_hip_yaw" ctrlrange="-333.0 333.0" />
    <motor name="r_hip_roll" joint="r_hip_roll" ctrlrange="-232.0 232.0" />
    <motor name="r_hip_pitch" joint="r_hip_pitch" ctrlrange="-263.0 263.0" />
    <motor name="r_knee" joint="r_knee" ctrlrange="-289.0 289.0" />
    <motor name="r_ankle_pitch" joint="r_ankle_pitch" ctrlrange="-222.0 222.0" />
    <motor name="r_ankle_roll" joint="r_ankle_roll" ctrlrange="-166.0 166.0" />
    <motor name="waist_yaw" joint="waist_yaw" ctrlrange="-303.0 303.0" />
    <motor name="waist_pitch" joint="waist_pitch" ctrlrange="-303.0 303.0" />
    <motor name="waist_roll" joint="waist_roll" ctrlrange="-303.0 303.0" />
    <motor name="l_shoulder1" joint="l_shoulder1" ctrlrange="-64.0 64.0" />
    <motor name="l_shoulder2" joint="l_shoulder2" ctrlrange="-64.0 64.0" />
    <motor name="l_shoulder3" joint="l_shoulder3" ctrlrange="-64.0 64.0" />
    <motor name="l_arm" joint="l_arm" ctrlrange="-64.0 64.0" />
    <motor name="l_elbow" joint="l_elbow" ctrlrange="-23.0 23.0" />
    <motor name="l_forearm" joint="l_forearm" ctrlrange="-23.0 23.0" />
    <motor name="l_wrist1" joint="l_wrist1" ctrlrange="-10.0 10.0" />
    <motor name="l_wrist2" joint="l_wrist2" ctrlrange="-10.0 10.0" />
    <motor name="neck_yaw" joint="neck_yaw" ctrlrange="-10.0 10.0" />
    <motor name="head_pitch" joint="head_pitch" ctrlrange="-10.0 10.0" />
    <motor name="r_shoulder1" joint="r_shoulder1" ctrlrange="-64.0 64.0" />
    <motor name="r_shoulder2" joint="r_shoulder2" ctrlrange="-64.0 64.0" />
    <motor name="r_shoulder3" joint="r_shoulder3" ctrlrange="-64.0 64.0" />
    <motor name="r_arm" joint="r_arm" ctrlrange="-64.0 64.0" />
    <motor name="r_elbow" joint="r_elbow" ctrlrange="-23.0 23.0" />
    <motor name="r_forearm" joint="r_forearm" ctrlrange="-23.0 23.0" />
    <motor name="r_wrist1" joint="r_wrist1" ctrlrange="-10.0 10.0" />
    <motor name="r_wrist2" joint="r_wrist2" ctrlrange="-10.0 10.0" />
  </actuator>
  <sensor>
    <force name="l_foot_force" site="l_foot_ft" />
    <torque name="l_foot_torque" site="l_foot_ft" />
    <force name="r_foot_force" site="r_foot_ft" />
    <torque name="r_foot_torque" site="r_foot_ft" />
    <gyro name="imu_gyro" site="imu" />
    <accelerometer name="imu_accel" site="imu" />
    <framequat name="imu_quat" objtype="site" objname="imu" />
  </sensor>
  <keyframe>
    <key name="stand" qpos="0.000000 0.000000 0.928532 1.000000 0.000000 0.000000 0.000000 0.000000 0.000000 -0.240000 0.600000 -0.360000 0.000000 0.000000 0.000000 -0.240000 0.600000 -0.360000 0.000000 0.000000 0.000000 0.000000 0.000000 0.174533 1.221730 0.000000 -1.570796 0.000000 0.000000 0.000000 0.000000 0.000000 0.000000 -0.174533 -1.221730 0.000000 1.570796 0.000000 0.000000 0.000000" ctrl="0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0" />
  </keyframe>
</mujoco>
