<?xml version="1.0"?>
<!--
  quad_x motor: 2216-class outrunner, 920 rpm/V, on a 4S LiPo (14.8 V nominal).
  JSBSim's brushless DC model (FGBrushLessDCMotor, JSBSim 1.2+) with the three
  motor constants: steady state rpm = (throttle * V - I * R) * Kv,
  I = Q / Kt + I0 with Kt = 60 / (2 pi Kv) N m/A. No battery sag is modelled.
  With the quad_x 10x4.7 propeller at sea level: 18.3 N static thrust,
  30.3 A and 10,830 rpm at full throttle (see docs/flight.md).
-->
<brushless_dc_motor name="quad_x 2216-920">
  <velocityconstant> 920 </velocityconstant>   <!-- Kv, rpm/V -->
  <coilresistance> 0.10 </coilresistance>      <!-- R, ohm (winding, ESC and leads) -->
  <noloadcurrent> 0.5 </noloadcurrent>         <!-- I0, A -->
  <maxvolts> 14.8 </maxvolts>                  <!-- V at throttle 1 -->
</brushless_dc_motor>
