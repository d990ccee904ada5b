<?xml version="1.0"?>
<!--
  skywalker_x8: a small electric flying-wing UAV (Skywalker X8 class: 3.364 kg, 2.1 m span) for skyform.

  Licence: this XML file (its structure, the stall blend table and every value we chose) is released
  under CC0-1.0 (public-domain dedication) by the skyform developers; the skyform code is
  Apache-2.0.  The published coefficients it contains are facts cited below.

  Sources
  [1] K. Gryte, R. Hann, M. Alam, J. Rohac, T. A. Johansen, T. I. Fossen, "Aerodynamic modeling of the
      Skywalker X8 Fixed-Wing Unmanned Aerial Vehicle", Int. Conf. on Unmanned Aircraft Systems
      (ICUAS), Dallas, 2018 (folk.ntnu.no/torarnj/icuasX8.pdf).  Geometry (S = 0.75 m^2,
      b = 2.1 m, c = 0.3571 m), mass 3.364 kg and every aerodynamic derivative below, as released by
      the authors in x8_param.mat (github.com/krisgry/x8), including their flight-test corrections
      (Cm_alpha = -0.4629, Cm_0 = 0.02275, Cm_delta_e = -0.2292; Cn_r = 6 x the XFLR5 value;
      Cl_0 = Cn_0 = CY_0 = 0 by symmetry).  Force model: CL = CL0 + CLa a + CLq c/(2V) q + CLde de;
      CD = CD0 + CDa1 a + CDa2 a^2 + CDb1 b + CDb2 b^2 + CDde de^2; Cm, CY, Cl, Cn linear.
  [2] R. W. Beard, T. W. McLain, "Small Unmanned Aircraft: Theory and Practice", Princeton University
      Press, 2012, chapter 4 (aerodynamic forces): the stall model used here, a sigmoid blend
      sigma(a) = (1 + e^(-M(a-a0)) + e^(M(a+a0))) / ((1 + e^(-M(a-a0))) (1 + e^(M(a+a0))))
      of the linear lift with flat-plate lift, CL = (1-sigma)(CL0 + CLa a) + sigma 2 sign(a) sin^2(a) cos(a),
      with M = 50 as in the book.
  Our choices (not published for the X8, stated so they can be replaced):
  - stall blend angle a0 = 14 deg (the X8 data set [1] is linear, fitted over attached flow).  The
    resulting table peaks at CLmax = 0.811 at alpha = 11.5 deg and drops to 0.22 by 18 deg, so a
    stall is observable; 1-g stall speed sqrt(2 m g / (rho0 S CLmax)) = 9.4 m/s.
  - inertia Ixx 0.325, Iyy 0.140, Izz 0.400, Ixz 0.029 kg m^2: the values the NTNU group reports for
    the X8 in a later identification study (Low-Hansen et al., 2025, as transcribed in public code;
    not checked against the original).  x8_param.mat's inertia (Jx 1.229, Jxz 0.934), flagged by its
    authors as rough, is not physically plausible for a flat wing (Jx > Jz, Jxz ~ Jx).
  - elevon authority: virtual elevator +/-25 deg, virtual aileron +/-20 deg (elevator = mean, aileron
    = half-difference of the two elevons, the convention of [1]); no servo dynamics.
  - propulsion: the thrust model of [1]'s simulator (x8 forces.m, adapted from [2], ch. 4),
    F = 0.5 rho S_prop C_prop Vd (Vd - V), Vd = V + throttle (k_motor - V), S_prop = 0.1018 m^2,
    C_prop = 1, but with k_motor = 30 m/s instead of 40 (40 gives ~100 N static thrust, about three
    times a real X8's; 30 gives 56 N static, 22 N at 18 m/s and a level top speed near 26.5 m/s).
    It is an external force; a zero-power engine carries the throttle so JSBSim's trim can move it.
    (JSBSim's propeller model is unusable here: FGPropulsion::GetSteadyState, run by the trim,
    marches the rpm from rest with 0.5 s Euler steps, which diverges for a 14 in propeller's
    inertia.)  No propeller torque or gyroscopic moment.
  - stall flag: JSBSim's built-in aero/stall-hyst-norm via hysteresis_limits (sets above 13 deg,
    clears below 9 deg), like the c172p model.
  The model was checked only in that JSBSim trims it in level flight from 10 to 26 m/s with the
  motor on, and the skyform inner loop flies it (tests/planner/test_envelope_derive.py,
  tests/verify/test_compliance.py); it is meant for simulation studies, not for certifying an aircraft.
-->
<?xml-stylesheet type="text/xsl" href="http://jsbsim.sourceforge.net/JSBSim.xsl"?>
<fdm_config name="skywalker_x8" version="2.0" release="ALPHA"
    xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
    xsi:noNamespaceSchemaLocation="http://jsbsim.sourceforge.net/JSBSim.xsd">

  <fileheader>
    <author>skyform developers</author>
    <filecreationdate>2026-12-13</filecreationdate>
    <version>1</version>
    <description>Skywalker X8-class electric flying wing, aerodynamics from Gryte et al. 2018</description>
    <license licenseName="CC0-1.0" licenseURL="https://creativecommons.org/publicdomain/zero/1.0/"/>
    <reference refID="Gryte2018" author="K. Gryte et al." title="Aerodynamic modeling of the Skywalker X8 Fixed-Wing Unmanned Aerial Vehicle" date="2018"/>
    <reference refID="Beard2012" author="R. W. Beard, T. W. McLain" title="Small Unmanned Aircraft: Theory and Practice" date="2012"/>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.75 </wingarea>
    <wingspan unit="M"> 2.1 </wingspan>
    <chord unit="M"> 0.35714 </chord>
    <htailarea unit="M2"> 0 </htailarea>
    <htailarm unit="M"> 0 </htailarm>
    <vtailarea unit="M2"> 0 </vtailarea>
    <vtailarm unit="M"> 0 </vtailarm>
    <!-- structural frame: x aft, y right, z up; the coefficients of [1] are about the CG -->
    <location name="AERORP" unit="M"> <x> 0.50 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0.20 </x> <y> 0 </y> <z> 0.05 </z> </location>
    <location name="VRP" unit="M"> <x> 0.50 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 0.325 </ixx>
    <iyy unit="KG*M2"> 0.140 </iyy>
    <izz unit="KG*M2"> 0.400 </izz>
    <ixz unit="KG*M2"> 0.029 </ixz>
    <emptywt unit="KG"> 3.364 </emptywt>
    <location name="CG" unit="M"> <x> 0.50 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions>
    <!-- belly skids only: the X8 is launched and belly-landed; skyform starts it in the air -->
    <contact type="STRUCTURE" name="NOSE_SKID">
      <location unit="M"> <x> 0.05 </x> <y> 0 </y> <z> -0.10 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 100 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_TIP">
      <location unit="M"> <x> 0.80 </x> <y> -1.05 </y> <z> -0.02 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 100 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_TIP">
      <location unit="M"> <x> 0.80 </x> <y> 1.05 </y> <z> -0.02 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 100 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="TAIL_SKID">
      <location unit="M"> <x> 0.95 </x> <y> 0 </y> <z> -0.08 </z> </location>
      <static_friction> 0.8 </static_friction> <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 2000 </spring_coeff> <damping_coeff unit="N/M/SEC"> 100 </damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion>
    <!-- a zero-power engine carries the throttle; thrust is the external force below -->
    <engine file="x8_throttle">
      <thruster file="x8_direct">
        <location unit="M"> <x> 1.00 </x> <y> 0 </y> <z> 0 </z> </location>
        <orient unit="DEG"> <pitch> 0 </pitch> <roll> 0 </roll> <yaw> 0 </yaw> </orient>
      </thruster>
    </engine>
  </propulsion>

  <external_reactions>
    <!-- Propeller thrust, the model of [1]'s simulator (after [2], sec. 4.3):
         F = 0.5 rho S_prop C_prop Vd (Vd - V), Vd = V + throttle (k_motor - V),
         S_prop = 0.1018 m^2 (= 1.0957 ft^2), C_prop = 1, k_motor = 30 m/s (= 98.43 ft/s; see header).
         English units throughout give lbf.  Along the body x axis through the CG (no torque). -->
    <force name="thrust" frame="BODY">
      <function>
        <product>
          <value> 0.5 </value>
          <property>atmosphere/rho-slugs_ft3</property>
          <value> 1.0957 </value>
          <sum>
            <property>velocities/vt-fps</property>
            <product>
              <property>fcs/throttle-pos-norm</property>
              <difference> <value> 98.425 </value> <property>velocities/vt-fps</property> </difference>
            </product>
          </sum>
          <product>
            <property>fcs/throttle-pos-norm</property>
            <difference> <value> 98.425 </value> <property>velocities/vt-fps</property> </difference>
          </product>
        </product>
      </function>
      <location unit="M"> <x> 0.50 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 1 </x> <y> 0 </y> <z> 0 </z> </direction>
    </force>
  </external_reactions>

  <flight_control name="X8 elevons">
    <!-- inert: declared so start-up code written for piston models (magnetos, starter) may write them -->
    <property>propulsion/magneto_cmd</property>
    <property>propulsion/starter_cmd</property>
    <!-- normalised commands as for every skyform airframe: elevator -1 = nose up, aileron +1 = roll right -->
    <channel name="Pitch">
      <summer name="fcs/pitch-trim-sum">
        <input>fcs/elevator-cmd-norm</input>
        <input>fcs/pitch-trim-cmd-norm</input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <aerosurface_scale name="fcs/elevator-control">
        <input>fcs/pitch-trim-sum</input>
        <range> <min> -0.43633 </min> <max> 0.43633 </max> </range>
        <output>fcs/elevator-pos-rad</output>
      </aerosurface_scale>
      <aerosurface_scale name="fcs/elevator-normalization">
        <input>fcs/elevator-pos-rad</input>
        <domain> <min> -0.43633 </min> <max> 0.43633 </max> </domain>
        <range> <min> -1 </min> <max> 1 </max> </range>
        <output>fcs/elevator-pos-norm</output>
      </aerosurface_scale>
    </channel>
    <channel name="Roll">
      <summer name="fcs/roll-trim-sum">
        <input>fcs/aileron-cmd-norm</input>
        <input>fcs/roll-trim-cmd-norm</input>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </summer>
      <aerosurface_scale name="fcs/aileron-control">
        <input>fcs/roll-trim-sum</input>
        <range> <min> -0.34907 </min> <max> 0.34907 </max> </range>
        <output>fcs/left-aileron-pos-rad</output>
      </aerosurface_scale>
      <!-- physical elevons (display only): left = elevator + aileron, right = elevator - aileron -->
      <fcs_function name="fcs/elevon-left-pos-rad">
        <function> <sum> <property>fcs/elevator-pos-rad</property> <property>fcs/left-aileron-pos-rad</property> </sum> </function>
      </fcs_function>
      <fcs_function name="fcs/elevon-right-pos-rad">
        <function> <difference> <property>fcs/elevator-pos-rad</property> <property>fcs/left-aileron-pos-rad</property> </difference> </function>
      </fcs_function>
    </channel>
  </flight_control>

  <aerodynamics>
    <alphalimits unit="DEG"> <min> -12 </min> <max> 11.5 </max> </alphalimits>
    <hysteresis_limits unit="DEG"> <min> 9 </min> <max> 13 </max> </hysteresis_limits>

    <axis name="DRAG">
      <function name="aero/force/drag">
        <description>CD0 + CDa1 a + CDa2 a^2 + CDb1 b + CDb2 b^2 + CDde de^2 [1]</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <value> 0.01970001181915082 </value>
            <product> <value> 0.079091463157662967 </value> <property>aero/alpha-rad</property> </product>
            <product> <value> 1.0554699867680841 </value> <property>aero/alpha-rad</property> <property>aero/alpha-rad</property> </product>
            <product> <value> -0.0058429803454153884 </value> <property>aero/beta-rad</property> </product>
            <product> <value> 0.14781193079241584 </value> <property>aero/beta-rad</property> <property>aero/beta-rad</property> </product>
            <product> <value> 0.063347396781802318 </value> <property>fcs/elevator-pos-rad</property> <property>fcs/elevator-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/side">
        <description>CYb b + CYp b/(2V) p + CYr b/(2V) r + CYda da [1]</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <product> <value> -0.22387215700254048 </value> <property>aero/beta-rad</property> </product>
            <product> <value> -0.13735505263157893 </value> <property>aero/bi2vel</property> <property>velocities/p-aero-rad_sec</property> </product>
            <product> <value> 0.083868768421052634 </value> <property>aero/bi2vel</property> <property>velocities/r-aero-rad_sec</property> </product>
            <product> <value> 0.043276402502774876 </value> <property>fcs/left-aileron-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="LIFT">
      <function name="aero/force/lift">
        <description>CL(a) [1] blended into flat-plate lift past stall [2] + CLq c/(2V) q + CLde de [1]</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <table name="aero/coefficient/CL-alpha">
              <independentVar lookup="row">aero/alpha-rad</independentVar>
              <tableData>
                        -1.57080  -0.0000   <!-- -90 deg -->
                        -1.39626  -0.3368   <!-- -80 deg -->
                        -1.22173  -0.6040   <!-- -70 deg -->
                        -1.04720  -0.7500   <!-- -60 deg -->
                        -0.87266  -0.7544   <!-- -50 deg -->
                        -0.69813  -0.6330   <!-- -40 deg -->
                        -0.52360  -0.4330   <!-- -30 deg -->
                        -0.34907  -0.2257   <!-- -20 deg -->
                        -0.33161  -0.2136   <!-- -19 deg -->
                        -0.31416  -0.2111   <!-- -18 deg -->
                        -0.29671  -0.2276   <!-- -17 deg -->
                        -0.27925  -0.2783   <!-- -16 deg -->
                        -0.26180  -0.3759   <!-- -15 deg -->
                        -0.24435  -0.5046   <!-- -14 deg -->
                        -0.22689  -0.6112   <!-- -13 deg -->
                        -0.20944  -0.6556   <!-- -12 deg -->
                        -0.19199  -0.6434   <!-- -11 deg -->
                        -0.17453  -0.5985   <!-- -10 deg -->
                        -0.15708  -0.5385   <!-- -9 deg -->
                        -0.13963  -0.4723   <!-- -8 deg -->
                        -0.12217  -0.4036   <!-- -7 deg -->
                        -0.10472  -0.3340   <!-- -6 deg -->
                        -0.08727  -0.2640   <!-- -5 deg -->
                        -0.06981  -0.1939   <!-- -4 deg -->
                        -0.05236  -0.1238   <!-- -3 deg -->
                        -0.03491  -0.0536   <!-- -2 deg -->
                        -0.01745   0.0166   <!-- -1 deg -->
                         0.00000   0.0867   <!-- 0 deg -->
                         0.01745   0.1569   <!-- 1 deg -->
                         0.03491   0.2271   <!-- 2 deg -->
                         0.05236   0.2972   <!-- 3 deg -->
                         0.06981   0.3673   <!-- 4 deg -->
                         0.08727   0.4374   <!-- 5 deg -->
                         0.10472   0.5073   <!-- 6 deg -->
                         0.12217   0.5767   <!-- 7 deg -->
                         0.13963   0.6449   <!-- 8 deg -->
                         0.14835   0.6779   <!-- 8.5 deg -->
                         0.15708   0.7098   <!-- 9 deg -->
                         0.16581   0.7398   <!-- 9.5 deg -->
                         0.17453   0.7669   <!-- 10 deg -->
                         0.18326   0.7894   <!-- 10.5 deg -->
                         0.19199   0.8051   <!-- 11 deg -->
                         0.20071   0.8109   <!-- 11.5 deg -->
                         0.20944   0.8033   <!-- 12 deg -->
                         0.21817   0.7783   <!-- 12.5 deg -->
                         0.22689   0.7336   <!-- 13 deg -->
                         0.23562   0.6696   <!-- 13.5 deg -->
                         0.24435   0.5913   <!-- 14 deg -->
                         0.25307   0.5072   <!-- 14.5 deg -->
                         0.26180   0.4270   <!-- 15 deg -->
                         0.27053   0.3581   <!-- 15.5 deg -->
                         0.27925   0.3041   <!-- 16 deg -->
                         0.28798   0.2652   <!-- 16.5 deg -->
                         0.29671   0.2394   <!-- 17 deg -->
                         0.30543   0.2239   <!-- 17.5 deg -->
                         0.31416   0.2162   <!-- 18 deg -->
                         0.32289   0.2140   <!-- 18.5 deg -->
                         0.33161   0.2158   <!-- 19 deg -->
                         0.34034   0.2202   <!-- 19.5 deg -->
                         0.34907   0.2266   <!-- 20 deg -->
                         0.36652   0.2427   <!-- 21 deg -->
                         0.38397   0.2615   <!-- 22 deg -->
                         0.40143   0.2816   <!-- 23 deg -->
                         0.41888   0.3025   <!-- 24 deg -->
                         0.43633   0.3238   <!-- 25 deg -->
                         0.45379   0.3455   <!-- 26 deg -->
                         0.47124   0.3673   <!-- 27 deg -->
                         0.48869   0.3892   <!-- 28 deg -->
                         0.50615   0.4111   <!-- 29 deg -->
                         0.52360   0.4330   <!-- 30 deg -->
                         0.61087   0.5390   <!-- 35 deg -->
                         0.69813   0.6330   <!-- 40 deg -->
                         0.78540   0.7071   <!-- 45 deg -->
                         0.87266   0.7544   <!-- 50 deg -->
                         0.95993   0.7698   <!-- 55 deg -->
                         1.04720   0.7500   <!-- 60 deg -->
                         1.13446   0.6943   <!-- 65 deg -->
                         1.22173   0.6040   <!-- 70 deg -->
                         1.30900   0.4830   <!-- 75 deg -->
                         1.39626   0.3368   <!-- 80 deg -->
                         1.48353   0.1730   <!-- 85 deg -->
                         1.57080   0.0000   <!-- 90 deg -->
              </tableData>
            </table>
            <product> <value> 3.87 </value> <property>aero/ci2vel</property> <property>velocities/q-aero-rad_sec</property> </product>
            <product> <value> 0.27807362017347131 </value> <property>fcs/elevator-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/roll">
        <description>Clb b + Clp b/(2V) p + Clr b/(2V) r + Clda da [1]</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <product> <value> -0.084896286396624165 </value> <property>aero/beta-rad</property> </product>
            <product> <value> -0.40419799999999995 </value> <property>aero/bi2vel</property> <property>velocities/p-aero-rad_sec</property> </product>
            <product> <value> 0.055520599999999996 </value> <property>aero/bi2vel</property> <property>velocities/r-aero-rad_sec</property> </product>
            <product> <value> 0.12018814125782745 </value> <property>fcs/left-aileron-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/pitch">
        <description>Cm0 + Cma a + Cmq c/(2V) q + Cmde de [1]</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <sum>
            <value> 0.02275 </value>
            <product> <value> -0.4629 </value> <property>aero/alpha-rad</property> </product>
            <product> <value> -1.3012370370370372 </value> <property>aero/ci2vel</property> <property>velocities/q-aero-rad_sec</property> </product>
            <product> <value> -0.2292 </value> <property>fcs/elevator-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/yaw">
        <description>Cnb b + Cnp b/(2V) p + Cnr b/(2V) r + Cnda da [1]</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <product> <value> 0.0283 </value> <property>aero/beta-rad</property> </product>
            <product> <value> 0.0043655115789473682 </value> <property>aero/bi2vel</property> <property>velocities/p-aero-rad_sec</property> </product>
            <product> <value> -0.072000000000000008 </value> <property>aero/bi2vel</property> <property>velocities/r-aero-rad_sec</property> </product>
            <product> <value> -0.00339 </value> <property>fcs/left-aileron-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
