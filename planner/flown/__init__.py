"""Missions flown by a real autopilot: ArduCopter and PX4 SITL, flight logs, planned
against flown.

`sitl` starts ArduCopter SITL and flies a plan in it, `px4` the same on PX4 SIH, both
with what `simulator` holds for any simulator (its process group, the MAVLink link that
flies it); `logs` reads what a vehicle flew from its telemetry, dataflash or ULog log;
`compare` sets it against the plan (per user, per leg, in total); `calibrate` fits a
vehicle profile to the legs flown. The report itself is `planner.flight.report`'s,
shared with the JSBSim flight check.
"""
