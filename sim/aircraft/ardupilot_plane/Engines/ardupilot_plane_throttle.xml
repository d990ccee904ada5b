<?xml version="1.0"?>
<!--
  ardupilot_plane_throttle: a zero-power electric engine (skyform; CC0-1.0).  It only carries the
  throttle channel (fcs/throttle-cmd-norm -> fcs/throttle-pos-norm) so that JSBSim's trim can move
  the throttle; the thrust itself is the external force "thrust" in ardupilot_plane.xml.
-->
<electric_engine name="ardupilot_plane_throttle">
  <power unit="WATTS"> 0 </power>
</electric_engine>
