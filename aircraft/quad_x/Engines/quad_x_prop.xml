<?xml version="1.0"?>
<!--
  quad_x propeller: 10 x 4.7 in two-blade slow-fly class (0.254 m).
  Coefficients are our own round figures for this class of propeller
  (static CT 0.110, CP 0.046; zero thrust near J = 0.66), not a measured data set.
  J = V_axial / (n D); thrust = CT rho n^2 D^4, power = CP rho n^3 D^5 (n in rev/s).
-->
<propeller name="quad_x 10x4.7" version="1.1">
  <!-- blade (15 g, 1/12 m L^2 = 8.1e-5) plus motor bell (2e-5) -->
  <ixx unit="KG*M2"> 1.0e-04 </ixx>
  <diameter unit="IN"> 10.0 </diameter>
  <numblades> 2 </numblades>
  <constspeed> 0 </constspeed>

  <table name="C_THRUST" type="internal">
    <tableData>
      0.00   0.110
      0.10   0.106
      0.20   0.097
      0.30   0.083
      0.40   0.064
      0.50   0.041
      0.60   0.015
      0.70  -0.012
    </tableData>
  </table>

  <table name="C_POWER" type="internal">
    <tableData>
      0.00   0.046
      0.10   0.046
      0.20   0.044
      0.30   0.040
      0.40   0.034
      0.50   0.026
      0.60   0.016
      0.70   0.005
    </tableData>
  </table>
</propeller>
