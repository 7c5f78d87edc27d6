<?xml version="1.0"?>
<!--
  quad_x: the planner's X-configuration quadrotor for the flight check, fitted to the
  quad that ArduCopter SITL flies (libraries/SITL/SIM_Frame.cpp, the default "quad"
  frame, default_model in SIM_Frame.h), so that the JSBSim check and SITL agree in wind
  (issue 20; docs/flight.md "quad_x and the SITL quad" says how each figure was fitted).

  Fitted to SITL:
    mass 3.0 kg (default_model.mass)
    drag: quadratic on each body axis, areaCd 0.1743 m^2 at SITL's density (0.1639 at
          sea level), plus the rotors' momentum drag (mdrag_coef 0.2, disc_area
          0.385 m^2), both as SIM_Frame.cpp computes them (see <aerodynamics>)
    tilt limit 30 deg: ArduCopter's ANGLE_MAX default 3000 cdeg (planner/flight/model.py)
    top airspeed at that tilt: 10.3 m/s, both in SITL's force balance and measured on
          SITL in head winds (the arducopter profile's max_airspeed_m_s)
  Our own (SITL's motor model and inner loops are not JSBSim's; the planner's
  controller flies it): 450 mm motor-to-motor diagonal frame, four 2216-class 920 rpm/V
  motors on 4S (14.8 V), 10x4.7 in two-blade propellers: static thrust 4 x 18.3 N,
  thrust-to-weight 2.49, hover throttle 0.59 (SITL's quad: hover 0.39 of its thrust
  curve, thrust-to-weight about 4; neither bounds a 30 deg lean).
    inertia Ixx 0.0225, Iyy 0.024, Izz 0.039 kg m^2 (the 2 kg build-up below, scaled
          by the mass ratio 1.5)

  Frames: structural x aft, y right, z up, origin at the centre of gravity.
  Motor order (PX4 "quad x"): 0 front right, 1 rear left, 2 front left, 3 rear right;
  0 and 1 turn counter-clockwise seen from above, 2 and 3 clockwise.
  No flight control system: the planner's Python controller writes
  fcs/throttle-cmd-norm[0..3] directly (JSBSim copies it to throttle-pos-norm).
-->
<fdm_config name="quad_x" version="2.0" release="BETA">
  <fileheader>
    <author> UAV mission planner team </author>
    <description> X quadrotor (3 kg) fitted to ArduCopter SITL's quad, for closed-loop trajectory checks </description>
  </fileheader>

  <metrics>
    <!-- the "wing" is only the drag reference: 1 m^2, so CD is the drag area -->
    <wingarea unit="M2"> 1.0 </wingarea>
    <wingspan unit="M"> 0.45 </wingspan>
    <chord unit="M"> 0.22 </chord>
    <location name="AERORP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="VRP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <!--
      Build-up of the original 2 kg vehicle (Ixx 0.015, Iyy 0.016, Izz 0.026): hub,
      battery and electronics 1.20 kg (box 0.16 x 0.10 x 0.08 m); motors and
      propellers 4 x 0.09 kg at 0.225 m radius; arms 4 x 0.06 kg; landing gear and
      wiring 0.20 kg about 0.10 m below the CG. Scaled by 1.5 to SITL's 3.0 kg, the
      same shape (SITL's own default would be m/4 (d/2)^2 = 0.023 on a 0.35 m frame).
    -->
    <ixx unit="KG*M2"> 0.0225 </ixx>
    <iyy unit="KG*M2"> 0.024 </iyy>
    <izz unit="KG*M2"> 0.039 </izz>
    <ixy unit="KG*M2"> 0 </ixy>
    <ixz unit="KG*M2"> 0 </ixz>
    <iyz unit="KG*M2"> 0 </iyz>
    <emptywt unit="KG"> 3.0 </emptywt>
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
    <!-- ArduPilot SITL's drag for its default quad (libraries/SITL/SIM_Frame.cpp,
         Frame::calculate_forces and Motor::calculate_forces), which ArduCopter SITL
         flies: a quadratic drag on each body axis, -1/2 rho areaCd v_i |v_i| for the
         air velocity v_i along axis i, plus a linear rotor (momentum) drag on each axis,
         -mdrag_coef sqrt(rho A_disc / 4) v_i sum_k sqrt(T_k) over the rotor thrusts T_k.
         A quadrotor has no useful lift surface, and its rotational damping comes from
         the controller. -->
    <function name="aero/coefficient/CD">
      <description>
        Quadratic drag area on each body axis, m^2 (on the 1 m^2 reference area).
        SIM_Frame.cpp Frame::init fits areaCd so that the default model (mass 3.0 kg,
        refSpd 15.08 m/s at refAngle 45 deg, mdrag_coef 0.2, disc_area 0.385 m^2, at
        refAlt 593 m where rho = 1.1568) balances m g tan 45 = 29.42 N less the momentum
        drag there (6.49 N): areaCd = 22.93 / (1/2 x 1.1568 x 15.08^2) = 0.1743 m^2.
        JSBSim flies at sea level (rho 1.225) and SITL's missions at about 634 m AMSL
        (home 584 m plus 50 m; rho 1.1522): 0.1743 x 1.1522 / 1.225 = 0.1639 gives
        SITL's force at the same airspeed.
      </description>
      <value> 0.1639 </value>
    </function>
    <function name="aero/coefficient/CDm">
      <description>
        Rotor momentum drag, N per m/s of air velocity per sqrt(N) of rotor thrust:
        mdrag_coef sqrt(rho disc_area / 4) = 0.2 sqrt(1.1522 x 0.385 / 4) = 0.0666
        (SIM_Motor.cpp, momentum_drag_factor; SITL's density at 634 m, as above).
        In JSBSim units the force is 0.0666 x (0.3048 ft/m) x sqrt(4.44822 N/lbf) /
        4.44822 = 0.144518 x CDm lbf per fps per sqrt(lbf).
      </description>
      <value> 0.0666 </value>
    </function>
    <function name="aero/rotor-root-thrust-sum">
      <description> sum over the rotors of sqrt(thrust), sqrt(lbf) </description>
      <sum>
        <sqrt> <abs> <property> propulsion/engine[0]/thrust-lbs </property> </abs> </sqrt>
        <sqrt> <abs> <property> propulsion/engine[1]/thrust-lbs </property> </abs> </sqrt>
        <sqrt> <abs> <property> propulsion/engine[2]/thrust-lbs </property> </abs> </sqrt>
        <sqrt> <abs> <property> propulsion/engine[3]/thrust-lbs </property> </abs> </sqrt>
      </sum>
    </function>
    <axis name="X">
      <function name="aero/force/x-quadratic">
        <description> -1/2 rho u |u| S CD on the body X axis </description>
        <product>
          <value> -0.5 </value>
          <property> atmosphere/rho-slugs_ft3 </property>
          <property> velocities/u-aero-fps </property>
          <abs> <property> velocities/u-aero-fps </property> </abs>
          <property> metrics/Sw-sqft </property>
          <property> aero/coefficient/CD </property>
        </product>
      </function>
      <function name="aero/force/x-momentum">
        <description> -CDm u sum sqrt(T_i), to lbf (see above) </description>
        <product>
          <value> -0.144518 </value>
          <property> aero/coefficient/CDm </property>
          <property> velocities/u-aero-fps </property>
          <property> aero/rotor-root-thrust-sum </property>
        </product>
      </function>
    </axis>
    <axis name="Y">
      <function name="aero/force/y-quadratic">
        <description> -1/2 rho v |v| S CD on the body Y axis </description>
        <product>
          <value> -0.5 </value>
          <property> atmosphere/rho-slugs_ft3 </property>
          <property> velocities/v-aero-fps </property>
          <abs> <property> velocities/v-aero-fps </property> </abs>
          <property> metrics/Sw-sqft </property>
          <property> aero/coefficient/CD </property>
        </product>
      </function>
      <function name="aero/force/y-momentum">
        <description> -CDm v sum sqrt(T_i), to lbf (see above) </description>
        <product>
          <value> -0.144518 </value>
          <property> aero/coefficient/CDm </property>
          <property> velocities/v-aero-fps </property>
          <property> aero/rotor-root-thrust-sum </property>
        </product>
      </function>
    </axis>
    <axis name="Z">
      <function name="aero/force/z-quadratic">
        <description> -1/2 rho w |w| S CD on the body Z axis </description>
        <product>
          <value> -0.5 </value>
          <property> atmosphere/rho-slugs_ft3 </property>
          <property> velocities/w-aero-fps </property>
          <abs> <property> velocities/w-aero-fps </property> </abs>
          <property> metrics/Sw-sqft </property>
          <property> aero/coefficient/CD </property>
        </product>
      </function>
      <function name="aero/force/z-momentum">
        <description> -CDm w sum sqrt(T_i), to lbf (see above) </description>
        <product>
          <value> -0.144518 </value>
          <property> aero/coefficient/CDm </property>
          <property> velocities/w-aero-fps </property>
          <property> aero/rotor-root-thrust-sum </property>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
