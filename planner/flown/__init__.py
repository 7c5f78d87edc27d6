"""Missions flown by a real autopilot: ArduCopter SITL, flight logs, planned against flown.

`sitl` starts the simulator and flies a plan in it; `logs` reads what a vehicle flew from
its telemetry or dataflash log; `compare` sets it against the plan (per user, per leg,
in total); `calibrate` fits a vehicle profile to the legs flown. The report itself is
`planner.flight.report`'s, shared with the JSBSim flight check.
"""
