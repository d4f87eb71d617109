<!--
  Franka Emika Panda with the Franka Hand, written for DemoBridge from primitives (no meshes).

  Kinematics: Franka's modified (Craig) DH parameters, as in demobridge_env/robot/panda_constants.py.
  Body i sits at pos = (a, -d sin(alpha), d cos(alpha)), quat = RotX(alpha) in body i-1, and turns
  about its own z-axis. The flange is TransZ(0.107) from link7; the hand is yawed -pi/4 there.

  Inertials of link1..link7: the identified dynamics of Gaz et al., "Dynamic Identification of
  the Franka Emika Panda Robot With Retrieval of Feasible Parameters Using Penalty-Based
  Optimization", IEEE RA-L 2019. Hand and fingers: plausible box-like values.

  Geom groups: 2 = visual (no contacts), 3 = collision (capsules and boxes). The planner's
  sphere table (collision_spheres.yaml) is generated from the collision geoms by
  scripts/generate_panda_spheres.py; rerun it after changing any collision geom.

  Attaching: the robot is the single tree under body "link0"; nothing else is in the worldbody.
  The option line matches what the scene compiler sets, for standalone use.
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <default>
    <default class="panda">
      <!-- armature: reflected rotor inertia (kg m^2); a little viscous joint friction. -->
      <joint armature="0.1" damping="1"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" rgba="0.95 0.95 0.95 1"/>
        <default class="visual_dark">
          <geom rgba="0.25 0.25 0.25 1"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3" contype="1" conaffinity="1" rgba="0.9 0.4 0.3 0.5"/>
        <!-- Rubber pads. priority=1: a pad's friction/solref/solimp govern its contacts, so a
             grasp does not depend on the object's contact settings. condim 4 adds torsional
             friction so a held object cannot spin about the grasp axis. solref at 2 timesteps
             and solimp close to 1 keep the contact (and, with impratio 10, its friction) stiff:
             about 0.4 mm penetration at 70 N and no measurable creep of a held 0.3 kg part. -->
        <default class="finger_pad">
          <geom type="box" condim="4" priority="1" friction="1.2 0.02 0.0001"
                solref="0.004 1" solimp="0.95 0.99 0.001 0.5 2"/>
        </default>
      </default>
      <!-- Finger slides, 0..40 mm each. armature 0.3 kg stands for the geared drive's reflected
           inertia; damping 600 N s/m limits the closing speed to about 0.12 m/s per finger at
           full force. The damping is a passive (implicitly integrated) joint force rather than
           the actuator's kv because a kv inside a saturated forcerange chatters bang-bang. -->
      <default class="finger">
        <joint type="slide" axis="0 1 0" range="0 0.04" armature="0.3" damping="600"/>
      </default>
      <!-- Joint position servos, forcerange = TAU_MAX. The env holds each target for 50 ms
           (20 Hz, 25 steps of 2 ms), so a moving target is a staircase whose mean lags the
           latest step by half a period. With (kv + damping) / kp close to 25 ms the servo's
           own velocity lag cancels that, and at the end of every control period the joint is
           within a fraction of a degree of its target (about 0.3 deg at 60 % of DQ_MAX). -->
      <default class="arm_big">
        <position kp="2000" kv="45" forcerange="-87 87"/>
      </default>
      <default class="arm_small">
        <position kp="300" kv="6" forcerange="-12 12"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <inertial pos="-0.041 0 0.05" mass="0.63" diaginertia="0.0032 0.0044 0.0046"/>
      <geom class="visual_dark" type="capsule" fromto="0 0 0.06 0 0 0.09" size="0.06"/>
      <geom class="visual_dark" type="capsule" fromto="-0.1 0 0.05 0 0 0.05" size="0.05"/>
      <geom class="collision" type="capsule" fromto="0 0 0.06 0 0 0.09" size="0.06"/>
      <geom class="collision" type="capsule" fromto="-0.1 0 0.05 0 0 0.05" size="0.05"/>

      <body name="link1" pos="0 0 0.333" gravcomp="1">
        <inertial pos="0.003875 0.002081 -0.04762" mass="4.970684"
                  fullinertia="0.70337 0.70661 0.009117 -0.000139 0.006772 0.019169"/>
        <joint name="joint1" axis="0 0 1" range="-2.8973 2.8973"/>
        <geom class="visual" type="capsule" fromto="0 0 -0.19 0 0 -0.05" size="0.06"/>
        <geom class="visual" type="capsule" fromto="0 -0.07 0 0 0 0" size="0.06"/>
        <geom class="collision" type="capsule" fromto="0 0 -0.19 0 0 -0.05" size="0.06"/>
        <geom class="collision" type="capsule" fromto="0 -0.07 0 0 0 0" size="0.06"/>

        <body name="link2" quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
          <inertial pos="-0.003141 -0.02872 0.003495" mass="0.646926"
                    fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 0.000704"/>
          <joint name="joint2" axis="0 0 1" range="-1.7628 1.7628"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 0 0.07" size="0.06"/>
          <geom class="visual" type="capsule" fromto="0 0 0 0 -0.2 0" size="0.06"/>
          <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.07" size="0.06"/>
          <geom class="collision" type="capsule" fromto="0 0 0 0 -0.2 0" size="0.06"/>

          <body name="link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865476 0 0"
                gravcomp="1">
            <inertial pos="0.027518 0.039252 -0.066502" mass="3.228604"
                      fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
            <joint name="joint3" axis="0 0 1" range="-2.8973 2.8973"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.15 0 0 -0.03" size="0.06"/>
            <geom class="visual_dark" type="capsule" fromto="0.0825 0 0 0.0825 0.07 0" size="0.055"/>
            <geom class="collision" type="capsule" fromto="0 0 -0.15 0 0 -0.03" size="0.06"/>
            <geom class="collision" type="capsule" fromto="0.0825 0 0 0.0825 0.07 0" size="0.055"/>

            <body name="link4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865476 0 0"
                  gravcomp="1">
              <inertial pos="-0.05317 0.104419 0.027454" mass="3.587895"
                        fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
              <joint name="joint4" axis="0 0 1" range="-3.0718 -0.0698"/>
              <geom class="visual_dark" type="capsule" fromto="0 0 0 0 0 0.07" size="0.055"/>
              <geom class="visual" type="capsule" fromto="0 0 0 -0.0825 0.05 0" size="0.055"/>
              <geom class="visual" type="capsule" fromto="-0.0825 0.05 0 -0.0825 0.13 0"
                    size="0.055"/>
              <geom class="collision" type="capsule" fromto="0 0 0 0 0 0.07" size="0.055"/>
              <geom class="collision" type="capsule" fromto="0 0 0 -0.0825 0.05 0" size="0.055"/>
              <geom class="collision" type="capsule" fromto="-0.0825 0.05 0 -0.0825 0.13 0"
                    size="0.055"/>

              <body name="link5" pos="-0.0825 0.384 0"
                    quat="0.7071067811865476 -0.7071067811865476 0 0" gravcomp="1">
                <inertial pos="-0.011953 0.041065 -0.038437" mass="1.225946"
                          fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 0.000229"/>
                <joint name="joint5" axis="0 0 1" range="-2.8973 2.8973"/>
                <geom class="visual" type="capsule" fromto="0 0 -0.26 0 0 -0.16" size="0.06"/>
                <geom class="visual" type="capsule" fromto="0 0.03 -0.16 0 0.065 -0.06"
                      size="0.045"/>
                <geom class="visual_dark" type="capsule" fromto="0 0.05 0 0 0.085 0" size="0.055"/>
                <geom class="collision" type="capsule" fromto="0 0 -0.26 0 0 -0.16" size="0.06"/>
                <geom class="collision" type="capsule" fromto="0 0.03 -0.16 0 0.065 -0.06"
                      size="0.045"/>
                <geom class="collision" type="capsule" fromto="0 0.05 0 0 0.085 0" size="0.055"/>

                <body name="link6" quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
                  <inertial pos="0.060149 -0.014117 -0.010517" mass="1.666555"
                            fullinertia="0.001964 0.004354 0.005433 0.000109 -0.001158 0.000341"/>
                  <joint name="joint6" axis="0 0 1" range="-0.0175 3.7525"/>
                  <geom class="visual" type="capsule" fromto="0 0 0 0.088 0 0" size="0.055"/>
                  <geom class="visual_dark" type="capsule" fromto="0.088 -0.01 0 0.088 0.03 0"
                        size="0.055"/>
                  <geom class="collision" type="capsule" fromto="0 0 0 0.088 0 0" size="0.055"/>
                  <geom class="collision" type="capsule" fromto="0.088 -0.01 0 0.088 0.03 0"
                        size="0.055"/>

                  <body name="link7" pos="0.088 0 0"
                        quat="0.7071067811865476 0.7071067811865476 0 0" gravcomp="1">
                    <inertial pos="0.010517 -0.004252 0.061597" mass="0.735522"
                              fullinertia="0.012516 0.010027 0.004815 -0.000428 -0.001196 -0.000741"/>
                    <joint name="joint7" axis="0 0 1" range="-2.8973 2.8973"/>
                    <geom class="visual_dark" type="capsule" fromto="0 0 0.04 0 0 0.062"
                          size="0.045"/>
                    <geom class="visual" type="capsule" fromto="0 0 0.08 0.045 0.045 0.08"
                          size="0.025"/>
                    <geom class="collision" type="capsule" fromto="0 0 0.04 0 0 0.062"
                          size="0.045"/>
                    <geom class="collision" type="capsule" fromto="0 0 0.08 0.045 0.045 0.08"
                          size="0.025"/>
                    <site name="flange" pos="0 0 0.107" size="0.005" group="4"/>

                    <body name="hand" pos="0 0 0.107" quat="0.9238795325112867 0 0 -0.3826834323650898"
                          gravcomp="1">
                      <inertial pos="-0.01 0 0.03" mass="0.73" diaginertia="0.001 0.0025 0.0017"/>
                      <geom class="visual" type="box" pos="0 0 0.0292" size="0.03 0.1 0.0292"/>
                      <geom class="collision" type="box" pos="0 0 0.0292" size="0.03 0.1 0.0292"/>
                      <site name="tcp" pos="0 0 0.1034" size="0.005" group="4"/>
                      <!-- Wrist camera: on the side of the hand, off the closing (y) axis, looking
                           past the fingertips at a point 18 cm out along the approach axis; the
                           fingers show at the bottom of the image. -->
                      <camera name="wrist" pos="0.06 0 0.065" xyaxes="0 1 0 0.886 0 0.463"
                              fovy="70" resolution="224 224"/>

                      <body name="left_finger" pos="0 0 0.0584" gravcomp="1">
                        <inertial pos="0 0.014 0.029" mass="0.015"
                                  diaginertia="3.97e-06 4.2e-06 8.7e-07"/>
                        <joint name="finger_joint1" class="finger"/>
                        <geom class="visual_dark" type="box" pos="0 0.016 0.027"
                              size="0.0105 0.008 0.027"/>
                        <geom class="visual" type="box" pos="0 0.004 0.045" size="0.0085 0.004 0.009"/>
                        <geom class="collision" type="box" pos="0 0.016 0.027"
                              size="0.0105 0.008 0.027"/>
                        <geom name="left_pad" class="finger_pad" pos="0 0.004 0.045"
                              size="0.0085 0.004 0.009"/>
                      </body>
                      <body name="right_finger" pos="0 0 0.0584" quat="0 0 0 1" gravcomp="1">
                        <inertial pos="0 0.014 0.029" mass="0.015"
                                  diaginertia="3.97e-06 4.2e-06 8.7e-07"/>
                        <joint name="finger_joint2" class="finger"/>
                        <geom class="visual_dark" type="box" pos="0 0.016 0.027"
                              size="0.0105 0.008 0.027"/>
                        <geom class="visual" type="box" pos="0 0.004 0.045" size="0.0085 0.004 0.009"/>
                        <geom class="collision" type="box" pos="0 0.016 0.027"
                              size="0.0105 0.008 0.027"/>
                        <geom name="right_pad" class="finger_pad" pos="0 0.004 0.045"
                              size="0.0085 0.004 0.009"/>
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

  <contact>
    <exclude body1="link0" body2="link1"/>
    <exclude body1="link1" body2="link2"/>
    <exclude body1="link2" body2="link3"/>
    <exclude body1="link3" body2="link4"/>
    <exclude body1="link4" body2="link5"/>
    <exclude body1="link5" body2="link6"/>
    <exclude body1="link6" body2="link7"/>
    <exclude body1="link7" body2="hand"/>
    <exclude body1="hand" body2="left_finger"/>
    <exclude body1="hand" body2="right_finger"/>
    <exclude body1="left_finger" body2="right_finger"/>
  </contact>

  <!-- finger_joint2 = finger_joint1: the gripper drives finger 1 and the coupling carries
       finger 2, so each finger squeezes with half of the gripper's force. -->
  <equality>
    <joint name="finger_coupling" joint1="finger_joint2" joint2="finger_joint1"
           polycoef="0 1 0 0 0" solref="0.004 1" solimp="0.99 0.999 0.001 0.5 2"/>
  </equality>

  <keyframe>
    <key name="home"
         qpos="0.0 -0.7853981633974483 0.0 -2.356194490192345 0.0 1.5707963267948966 0.7853981633974483 0.04 0.04"
         ctrl="0.0 -0.7853981633974483 0.0 -2.356194490192345 0.0 1.5707963267948966 0.7853981633974483 0.04"/>
  </keyframe>

  <!-- gripper: ctrl is the finger travel (0.04 = open). kp 10000 N/m saturates the 140 N limit
       (70 N per finger) 14 mm short of the target, so any part wider than 28 mm is held with
       the full force. -->
  <actuator>
    <position name="actuator1" joint="joint1" class="arm_big" ctrlrange="-2.8973 2.8973"/>
    <position name="actuator2" joint="joint2" class="arm_big" ctrlrange="-1.7628 1.7628"/>
    <position name="actuator3" joint="joint3" class="arm_big" ctrlrange="-2.8973 2.8973"/>
    <position name="actuator4" joint="joint4" class="arm_big" ctrlrange="-3.0718 -0.0698"/>
    <position name="actuator5" joint="joint5" class="arm_small" ctrlrange="-2.8973 2.8973"/>
    <position name="actuator6" joint="joint6" class="arm_small" ctrlrange="-0.0175 3.7525"/>
    <position name="actuator7" joint="joint7" class="arm_small" ctrlrange="-2.8973 2.8973"/>
    <position name="gripper" joint="finger_joint1" class="panda" ctrlrange="0 0.04" kp="10000"
              forcerange="-140 140"/>
  </actuator>
</mujoco>
