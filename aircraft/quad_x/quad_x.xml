<?xml version="1.0"?>
<!--
  quad_x: our own small X-configuration quadrotor for the planner's flight check.

  Class: 450 mm motor-to-motor diagonal frame, 2.0 kg take-off mass, four 2216-class
  920 rpm/V motors on 3S (11.1 V), 10x4.7 in two-blade propellers.
  Figures (docs/flight.md says how each was obtained):
    mass 2.0 kg; Ixx 0.015, Iyy 0.016, Izz 0.026 kg m^2
    static thrust 4 x 11.2 N at full throttle -> thrust-to-weight 2.29; hover throttle 0.626
    drag: reference area 0.10 m^2 x CD 0.65 = drag area 0.065 m^2 (body, arms and
          rotor H-force lumped), acting against the air-relative velocity
    top speed at the 35 deg tilt limit: ~18.6 m/s (drag = m g tan 35)

  Frames: structural x aft, y right, z up, origin at the centre of gravity.
  Motor order (PX4 "quad x"): 0 front right, 1 rear left, 2 front left, 3 rear right;
  0 and 1 turn counter-clockwise seen from above, 2 and 3 clockwise.
  No flight control system: the planner's Python controller writes
  fcs/throttle-cmd-norm[0..3] directly (JSBSim copies it to throttle-pos-norm).
-->
<fdm_config name="quad_x" version="2.0" release="BETA">
  <fileheader>
    <author> UAV mission planner team </author>
    <description> Small X quadrotor (2 kg) for closed-loop trajectory checks </description>
  </fileheader>

  <metrics>
    <!-- the "wing" is only the drag reference: area S in qbar * S * CD -->
    <wingarea unit="M2"> 0.10 </wingarea>
    <wingspan unit="M"> 0.45 </wingspan>
    <chord unit="M"> 0.22 </chord>
    <location name="AERORP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="VRP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <!--
      Build-up: hub, 3S 5000 mAh battery and electronics 1.20 kg (box 0.16 x 0.10 x
      0.08 m); motors and propellers 4 x 0.09 kg at 0.225 m radius; arms 4 x 0.06 kg;
      landing gear and wiring 0.20 kg about 0.10 m below the CG.
    -->
    <ixx unit="KG*M2"> 0.015 </ixx>
    <iyy unit="KG*M2"> 0.016 </iyy>
    <izz unit="KG*M2"> 0.026 </izz>
    <ixy unit="KG*M2"> 0 </ixy>
    <ixz unit="KG*M2"> 0 </ixz>
    <iyz unit="KG*M2"> 0 </iyz>
    <emptywt unit="KG"> 2.0 </emptywt>
    <location name="CG" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <!-- four skid ends 0.10 m below the CG; about 2.5 mm static deflection -->
    <contact type="BOGEY" name="skid front left">
      <location unit="M"> <x> -0.10 </x> <y> -0.12 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.5 </rolling_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="BOGEY" name="skid front right">
      <location unit="M"> <x> -0.10 </x> <y>  0.12 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.5 </rolling_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="BOGEY" name="skid rear left">
      <location unit="M"> <x>  0.10 </x> <y> -0.12 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.5 </rolling_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="BOGEY" name="skid rear right">
      <location unit="M"> <x>  0.10 </x> <y>  0.12 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.5 </rolling_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion>
    <!-- motor 0: front right, turning counter-clockwise seen from above -->
    <engine file="quad_x_motor" name="motor 0 front right">
      <thruster file="quad_x_prop">
        <location unit="M"> <x> -0.159 </x> <y>  0.159 </y> <z> 0.030 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 90 </pitch> <yaw> 0 </yaw> </orient>
        <sense>  1.0 </sense>
        <p_factor> 0.0 </p_factor>
      </thruster>
    </engine>
    <!-- motor 1: rear left, turning counter-clockwise seen from above -->
    <engine file="quad_x_motor" name="motor 1 rear left">
      <thruster file="quad_x_prop">
        <location unit="M"> <x>  0.159 </x> <y> -0.159 </y> <z> 0.030 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 90 </pitch> <yaw> 0 </yaw> </orient>
        <sense>  1.0 </sense>
        <p_factor> 0.0 </p_factor>
      </thruster>
    </engine>
    <!-- motor 2: front left, turning clockwise seen from above -->
    <engine file="quad_x_motor" name="motor 2 front left">
      <thruster file="quad_x_prop">
        <location unit="M"> <x> -0.159 </x> <y> -0.159 </y> <z> 0.030 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 90 </pitch> <yaw> 0 </yaw> </orient>
        <sense> -1.0 </sense>
        <p_factor> 0.0 </p_factor>
      </thruster>
    </engine>
    <!-- motor 3: rear right, turning clockwise seen from above -->
    <engine file="quad_x_motor" name="motor 3 rear right">
      <thruster file="quad_x_prop">
        <location unit="M"> <x>  0.159 </x> <y>  0.159 </y> <z> 0.030 </z> </location>
        <orient unit="DEG"> <roll> 0 </roll> <pitch> 90 </pitch> <yaw> 0 </yaw> </orient>
        <sense> -1.0 </sense>
        <p_factor> 0.0 </p_factor>
      </thruster>
    </engine>
  </propulsion>

  <aerodynamics>
    <!-- Only a drag force along the air-relative velocity: a quadrotor has no
         useful lift surface, and its rotational damping comes from the controller. -->
    <function name="aero/coefficient/CD">
      <description> Body drag coefficient on the 0.10 m^2 reference area </description>
      <value> 0.65 </value>
    </function>
    <axis name="DRAG">
      <function name="aero/force/drag_body">
        <description> Drag = qbar * S * CD </description>
        <product>
          <property> aero/qbar-area </property>
          <property> aero/coefficient/CD </property>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
