"""MAVLink mission export (.plan / .waypoints) and transfer to an autopilot."""

from planner.mavlink.plan_file import (
    FenceCircle,
    FencePolygon,
    MissionItem,
    MissionPlan,
    Waypoint,
    WireItem,
    build_mission,
    check_plan_dict,
    from_mavlink_items,
    load_mission,
    plan_from_dict,
    plan_from_waypoints_text,
    plan_to_dict,
    plan_to_waypoints_text,
    save_mission,
    to_mavlink_items,
)

__all__ = [
    "FenceCircle",
    "FencePolygon",
    "MissionItem",
    "MissionPlan",
    "Waypoint",
    "WireItem",
    "build_mission",
    "check_plan_dict",
    "from_mavlink_items",
    "load_mission",
    "plan_from_dict",
    "plan_from_waypoints_text",
    "plan_to_dict",
    "plan_to_waypoints_text",
    "save_mission",
    "to_mavlink_items",
]
