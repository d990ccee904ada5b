<?xml version="1.0"?>
<!--
  ardupilot_plane: a JSBSim model of ArduPilot SITL's built-in "plane" physics (the simulator that
  "arduplane - -model plane" flies, a 2 kg trainer), written for skyform so that our own SITL can fly
  the missions the real autopilot flies.

  Licence: this XML file (its structure, the tables we computed and every choice stated below) is
  released under CC0-1.0 (public-domain dedication) by the skyform developers.  It contains no
  ArduPilot code; the numbers it uses are the model's published constants, cited here as facts.

  Source: ArduPilot, libraries/SITL/SIM_Plane.h and SIM_Plane.cpp (github.com/ArduPilot/ardupilot,
  GPLv3; read at commits bf3bb3fa (SIM_Plane.h) and 05c3a9e3 (SIM_Plane.cpp); the coefficients are
  those of last_letter's skywalker_2013/aerodynamics.yaml, G. Zogopoulos-Papaliakos), with the
  binary we test against (ArduPlane V4.7.0-dev f224221f, /work/shared/ardupilot) checked by flight
  (sim/data/arduplane_plane.json):
  - mass 2.0 kg; wing area S 0.45 m^2, span b 1.88 m, chord c 0.24 m (aspect ratio b^2/S 7.854).
  - lift, the Beard and McLain sigmoid stall blend (Small Unmanned Aircraft, Princeton 2012, ch. 4):
      sigma(a) = (1 + e^(-M(a-a0)) + e^(M(a+a0))) / ((1 + e^(-M(a-a0))) (1 + e^(M(a+a0))))
      CL(a) = (1 - sigma) (CL0 + CLa a) + sigma 2 sign(a) sin^2(a) cos(a)
    with CL0 0.56, CLa 6.9 /rad, a0 (alpha_stall) 0.4712 rad, M (mcoeff) 50, alpha clamped to
    [a0 - 0.8, a0 + 0.8] rad before evaluation.  The table below is that formula evaluated by us
    (0.25 deg steps through the stall); it peaks at CLmax 3.250 at alpha 23.5 deg and falls to 0.52
    by 33 deg; below -18.84 deg (the clamp) it stays at -1.708.  No lift from q or the elevator
    (c_lift_q = c_lift_deltae = 0).
  - drag CD = c_drag_p + (CL0 + CLa a)^2 / (pi e AR), c_drag_p 0.1, Oswald e 0.9 (the linear lift,
    unclamped, as the source does); c_drag_q = c_drag_deltae = 0.  (SIM_Plane.h at bf3bb3fa still
    has c_drag_p 0.0025, later versions 0.1; the binary flies like 0.1: 48 % throttle at 22 m/s
    EAS, full-throttle level speed 31.9 m/s EAS, measured; 0.0025 would give ~200 m/s.)
  - side force CY = -0.98 beta - 0.2 dr; roll Cl = -0.12 beta - 1.0 bp/2V + 0.14 br/2V + 0.25 da
    - 0.037 dr; pitch Cm = 0.045 - 0.7 alpha - 20 cq/2V + 1.0 de; yaw Cn = 0.25 beta + 0.022 bp/2V
    - 1.0 br/2V + 0.1 dr (c_y_p = c_y_r = c_y_deltaa = c_l_0 = c_n_0 = c_n_deltaa = 0).
  - the aerodynamic forces act at CGOffset (-0.15, 0, -0.05) m (body x forward, z down) from the
    CG, i.e. 0.15 m aft of and 0.05 m above it: AERORP below, JSBSim adds r x F.  This offset makes
    the lift a strong nose-down moment (dCm/dCL = -0.625): with full up elevator the model trims at
    only alpha ~6 deg, CL ~1.2, so in 1-g flight it is elevator-limited at ~7.2 m/s EAS long before
    the wing stalls (static CLmax 3.25 would allow 4.7 m/s).
  - thrust = throttle x thrust_scale along body x through the CG, thrust_scale = m g / hover_throttle
    = 2 x 9.80665 / 0.7 = 28.02 N (6.299 lbf), independent of airspeed; no propeller moments.
  - SIM_Plane applies its aerodynamic moments directly as angular accelerations (unit inertia): the
    inertia here is 1 kg m^2 about every axis (no products), which JSBSim then integrates the same
    way (omega x I omega = 0).
  - control inputs: SIM_Plane's deflections are servo outputs normalised as (PWM - 1500) / 500;
    ArduPlane's default SERVOn_MIN/MAX 1100/1900 (plane.parm leaves them) limit them to +-0.8,
    which is the travel here.  JSBSim conventions for the commands: elevator -1 = nose up (de = -0.8
    elevator-cmd), aileron +1 = roll right (da = +0.8 aileron-cmd), rudder +1 = nose left as in the
    c172p (dr = -0.8 rudder-cmd).  No servo lag.
  - air data: SIM_Plane evaluates its forces with the sea-level density 1.225 kg/m^3 and the
    equivalent airspeed (SIM_Aircraft::update_eas_airspeed), i.e. the same dynamic pressure as
    JSBSim's true airspeed with the ISA density at altitude.  Rate terms use b/2V with JSBSim's true
    airspeed (SIM_Plane: the EAS), a 3 % difference in damping at 600 m.
  Our choices (not in the source): the stall flag aero/stall-hyst-norm (sets above 23.5 deg, clears
  below 20 deg); ground contacts (skyform starts the model in the air); the beta-dependence of the
  drag's direction (JSBSim rotates wind-axis forces by alpha and beta, SIM_Plane by alpha only).
  Checked: JSBSim trims it level from 9 to 31 m/s and the skyform inner loop flies it
  (tests/planner/test_airframe_ardupilot_plane.py); it is a reproduction of a debugging model, "not even
  close to reality" in its authors' words, meant for comparing our SITL with ArduPilot's.
-->
<?xml-stylesheet type="text/xsl" href="http://jsbsim.sourceforge.net/JSBSim.xsl"?>
<fdm_config name="ardupilot_plane" version="2.0" release="ALPHA"
    xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
    xsi:noNamespaceSchemaLocation="http://jsbsim.sourceforge.net/JSBSim.xsd">

  <fileheader>
    <author>skyform developers</author>
    <filecreationdate>2026-12-17</filecreationdate>
    <version>1</version>
    <description>ArduPilot SITL "plane" physics (SIM_Plane, last_letter skywalker_2013 coefficients) as a JSBSim model</description>
    <license licenseName="CC0-1.0" licenseURL="https://creativecommons.org/publicdomain/zero/1.0/"/>
    <reference refID="SIM_Plane" author="ArduPilot" title="libraries/SITL/SIM_Plane.h, SIM_Plane.cpp" date="2025"/>
    <reference refID="Beard2012" author="R. W. Beard, T. W. McLain" title="Small Unmanned Aircraft: Theory and Practice" date="2012"/>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.45 </wingarea>
    <wingspan unit="M"> 1.88 </wingspan>
    <chord unit="M"> 0.24 </chord>
    <htailarea unit="M2"> 0 </htailarea>
    <htailarm unit="M"> 0 </htailarm>
    <vtailarea unit="M2"> 0 </vtailarea>
    <vtailarm unit="M"> 0 </vtailarm>
    <!-- structural frame: x aft, y right, z up.  The forces act 0.15 m aft of and 0.05 m above the
         CG (SIM_Plane CGOffset); the moment coefficients below are about that point -->
    <location name="AERORP" unit="M"> <x> 0.65 </x> <y> 0 </y> <z> 0.05 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0.30 </x> <y> 0 </y> <z> 0.05 </z> </location>
    <location name="VRP" unit="M"> <x> 0.50 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <!-- unit inertia: SIM_Plane integrates its moments as angular accelerations -->
    <ixx unit="KG*M2"> 1.0 </ixx>
    <iyy unit="KG*M2"> 1.0 </iyy>
    <izz unit="KG*M2"> 1.0 </izz>
    <ixz unit="KG*M2"> 0.0 </ixz>
    <emptywt unit="KG"> 2.0 </emptywt>
    <location name="CG" unit="M"> <x> 0.50 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <!-- a tricycle of skids 0.1 m below the CG (SIM_Plane frame_height 0.1 m); unused in flight -->
    <contact type="STRUCTURE" name="NOSE">
      <location unit="M"> <x> 0.20 </x> <y> 0 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_MAIN">
      <location unit="M"> <x> 0.60 </x> <y> -0.20 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_MAIN">
      <location unit="M"> <x> 0.60 </x> <y> 0.20 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_TIP">
      <location unit="M"> <x> 0.60 </x> <y> -0.94 </y> <z> 0.00 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_TIP">
      <location unit="M"> <x> 0.60 </x> <y> 0.94 </y> <z> 0.00 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 1000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 60 </damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion>
    <!-- a zero-power engine carries the throttle; thrust is the external force below -->
    <engine file="ardupilot_plane_throttle">
      <thruster file="ardupilot_plane_direct">
        <location unit="M"> <x> 0.50 </x> <y> 0 </y> <z> 0 </z> </location>
        <orient unit="DEG"> <pitch> 0 </pitch> <roll> 0 </roll> <yaw> 0 </yaw> </orient>
      </thruster>
    </engine>
  </propulsion>

  <external_reactions>
    <!-- SIM_Plane thrust: throttle x 28.02 N (6.299 lbf), along body x through the CG -->
    <force name="thrust" frame="BODY">
      <function>
        <product>
          <value> 6.2989 </value>
          <property>fcs/throttle-pos-norm</property>
        </product>
      </function>
      <location unit="M"> <x> 0.50 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 1 </x> <y> 0 </y> <z> 0 </z> </direction>
    </force>
  </external_reactions>

  <flight_control name="ArduPilot SITL plane">
    <!-- inert: declared so start-up code written for piston models (magnetos, starter) may write them -->
    <property>propulsion/magneto_cmd</property>
    <property>propulsion/starter_cmd</property>
    <channel name="Pitch">
      <summer name="fcs/pitch-trim-sum">
        <input>fcs/elevator-cmd-norm</input>
        <input>fcs/pitch-trim-cmd-norm</input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <pure_gain name="fcs/elevator-pos-norm">
        <input>fcs/pitch-trim-sum</input>
        <gain> 1.0 </gain>
      </pure_gain>
      <!-- SIM_Plane elevator input (servo units, + = nose up): -0.8 x the JSBSim command -->
      <pure_gain name="fcs/elevator-sitl">
        <input>fcs/pitch-trim-sum</input>
        <gain> -0.8 </gain>
      </pure_gain>
    </channel>
    <channel name="Roll">
      <summer name="fcs/roll-trim-sum">
        <input>fcs/aileron-cmd-norm</input>
        <input>fcs/roll-trim-cmd-norm</input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <!-- SIM_Plane aileron input (servo units, + = roll right) -->
      <pure_gain name="fcs/aileron-sitl">
        <input>fcs/roll-trim-sum</input>
        <gain> 0.8 </gain>
      </pure_gain>
    </channel>
    <channel name="Yaw">
      <summer name="fcs/yaw-trim-sum">
        <input>fcs/rudder-cmd-norm</input>
        <input>fcs/yaw-trim-cmd-norm</input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <!-- SIM_Plane rudder input (servo units, + = nose right); JSBSim rudder +1 = nose left -->
      <pure_gain name="fcs/rudder-sitl">
        <input>fcs/yaw-trim-sum</input>
        <gain> -0.8 </gain>
      </pure_gain>
    </channel>
  </flight_control>

  <aerodynamics>
    <alphalimits unit="DEG"> <min> -18.84 </min> <max> 23.5 </max> </alphalimits>
    <hysteresis_limits unit="DEG"> <min> 20 </min> <max> 23.5 </max> </hysteresis_limits>

    <axis name="DRAG">
      <function name="aero/force/drag">
        <description>CD = 0.1 + (0.56 + 6.9 alpha)^2 / (pi 0.9 7.854) (SIM_Plane dragCoeff)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <value> 0.1 </value>
            <quotient>
              <pow>
                <sum>
                  <value> 0.56 </value>
                  <product> <value> 6.9 </value> <property>aero/alpha-rad</property> </product>
                </sum>
                <value> 2 </value>
              </pow>
              <value> 22.2073 </value>
            </quotient>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/side">
        <description>CY = -0.98 beta - 0.2 dr</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <product> <value> -0.98 </value> <property>aero/beta-rad</property> </product>
            <product> <value> -0.2 </value> <property>fcs/rudder-sitl</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="LIFT">
      <function name="aero/force/lift">
        <description>CL(alpha), SIM_Plane liftCoeff (sigmoid stall blend) evaluated on a grid</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <table name="aero/coefficient/CL-alpha">
            <independentVar lookup="row">aero/alpha-rad</independentVar>
            <tableData>
                        -1.57080  -1.7075   <!-- -90 deg -->
                        -0.32882  -1.7075   <!-- -18.84 deg -->
                        -0.31416  -1.6071   <!-- -18 deg -->
                        -0.27925  -1.3668   <!-- -16 deg -->
                        -0.24435  -1.1260   <!-- -14 deg -->
                        -0.20944  -0.8851   <!-- -12 deg -->
                        -0.17453  -0.6443   <!-- -10 deg -->
                        -0.13963  -0.4034   <!-- -8 deg -->
                        -0.10472  -0.1626   <!-- -6 deg -->
                        -0.06981   0.0783   <!-- -4 deg -->
                        -0.03491   0.3191   <!-- -2 deg -->
                         0.00000   0.5600   <!-- 0 deg -->
                         0.03491   0.8009   <!-- 2 deg -->
                         0.06981   1.0417   <!-- 4 deg -->
                         0.10472   1.2826   <!-- 6 deg -->
                         0.13963   1.5234   <!-- 8 deg -->
                         0.17453   1.7643   <!-- 10 deg -->
                         0.20944   2.0051   <!-- 12 deg -->
                         0.24435   2.2460   <!-- 14 deg -->
                         0.27925   2.4867   <!-- 16 deg -->
                         0.31416   2.7267   <!-- 18 deg -->
                         0.34907   2.9624   <!-- 20 deg -->
                         0.35343   2.9910   <!-- 20.25 deg -->
                         0.35779   3.0192   <!-- 20.5 deg -->
                         0.36216   3.0468   <!-- 20.75 deg -->
                         0.36652   3.0739   <!-- 21 deg -->
                         0.37088   3.1002   <!-- 21.25 deg -->
                         0.37525   3.1255   <!-- 21.5 deg -->
                         0.37961   3.1496   <!-- 21.75 deg -->
                         0.38397   3.1723   <!-- 22 deg -->
                         0.38834   3.1930   <!-- 22.25 deg -->
                         0.39270   3.2116   <!-- 22.5 deg -->
                         0.39706   3.2273   <!-- 22.75 deg -->
                         0.40143   3.2395   <!-- 23 deg -->
                         0.40579   3.2475   <!-- 23.25 deg -->
                         0.41015   3.2503   <!-- 23.5 deg -->
                         0.41452   3.2468   <!-- 23.75 deg -->
                         0.41888   3.2358   <!-- 24 deg -->
                         0.42324   3.2160   <!-- 24.25 deg -->
                         0.42761   3.1857   <!-- 24.5 deg -->
                         0.43197   3.1433   <!-- 24.75 deg -->
                         0.43633   3.0873   <!-- 25 deg -->
                         0.44070   3.0162   <!-- 25.25 deg -->
                         0.44506   2.9289   <!-- 25.5 deg -->
                         0.44942   2.8247   <!-- 25.75 deg -->
                         0.45379   2.7038   <!-- 26 deg -->
                         0.45815   2.5672   <!-- 26.25 deg -->
                         0.46251   2.4168   <!-- 26.5 deg -->
                         0.46688   2.2558   <!-- 26.75 deg -->
                         0.47124   2.0877   <!-- 27 deg -->
                         0.47560   1.9171   <!-- 27.25 deg -->
                         0.47997   1.7482   <!-- 27.5 deg -->
                         0.48433   1.5853   <!-- 27.75 deg -->
                         0.48869   1.4318   <!-- 28 deg -->
                         0.49306   1.2905   <!-- 28.25 deg -->
                         0.49742   1.1629   <!-- 28.5 deg -->
                         0.50178   1.0499   <!-- 28.75 deg -->
                         0.50615   0.9515   <!-- 29 deg -->
                         0.51051   0.8671   <!-- 29.25 deg -->
                         0.51487   0.7957   <!-- 29.5 deg -->
                         0.51924   0.7361   <!-- 29.75 deg -->
                         0.52360   0.6868   <!-- 30 deg -->
                         0.52796   0.6466   <!-- 30.25 deg -->
                         0.53233   0.6142   <!-- 30.5 deg -->
                         0.53669   0.5884   <!-- 30.75 deg -->
                         0.54105   0.5681   <!-- 31 deg -->
                         0.54542   0.5524   <!-- 31.25 deg -->
                         0.54978   0.5405   <!-- 31.5 deg -->
                         0.55414   0.5318   <!-- 31.75 deg -->
                         0.55851   0.5257   <!-- 32 deg -->
                         0.57596   0.5189   <!-- 33 deg -->
                         0.59341   0.5276   <!-- 34 deg -->
                         0.61087   0.5429   <!-- 35 deg -->
                         0.69813   0.6331   <!-- 40 deg -->
                         0.78540   0.7071   <!-- 45 deg -->
                         0.87266   0.7544   <!-- 50 deg -->
                         0.95993   0.7698   <!-- 55 deg -->
                         1.04720   0.7500   <!-- 60 deg -->
                         1.13446   0.6943   <!-- 65 deg -->
                         1.22173   0.6040   <!-- 70 deg -->
                         1.27130   0.5389   <!-- 72.84 deg -->
                         1.57080   0.5389   <!-- 90 deg -->
            </tableData>
          </table>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/roll">
        <description>Cl = -0.12 beta - 1.0 bp/2V + 0.14 br/2V + 0.25 da - 0.037 dr</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <product> <value> -0.12 </value> <property>aero/beta-rad</property> </product>
            <product> <value> -1.0 </value> <property>aero/bi2vel</property> <property>velocities/p-aero-rad_sec</property> </product>
            <product> <value> 0.14 </value> <property>aero/bi2vel</property> <property>velocities/r-aero-rad_sec</property> </product>
            <product> <value> 0.25 </value> <property>fcs/aileron-sitl</property> </product>
            <product> <value> -0.037 </value> <property>fcs/rudder-sitl</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/pitch">
        <description>Cm = 0.045 - 0.7 alpha - 20 cq/2V + 1.0 de</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <sum>
            <value> 0.045 </value>
            <product> <value> -0.7 </value> <property>aero/alpha-rad</property> </product>
            <product> <value> -20.0 </value> <property>aero/ci2vel</property> <property>velocities/q-aero-rad_sec</property> </product>
            <product> <value> 1.0 </value> <property>fcs/elevator-sitl</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/yaw">
        <description>Cn = 0.25 beta + 0.022 bp/2V - 1.0 br/2V + 0.1 dr</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <product> <value> 0.25 </value> <property>aero/beta-rad</property> </product>
            <product> <value> 0.022 </value> <property>aero/bi2vel</property> <property>velocities/p-aero-rad_sec</property> </product>
            <product> <value> -1.0 </value> <property>aero/bi2vel</property> <property>velocities/r-aero-rad_sec</property> </product>
            <product> <value> 0.1 </value> <property>fcs/rudder-sitl</property> </product>
          </sum>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
