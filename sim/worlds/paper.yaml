# How the paper's mission units and steps map to metres and seconds when UAVs have bodies
# (the `multirotor` motion model and the MAVLink simulator). One place for these numbers.
name: paper
description: The paper's 16 x 16 x 3 unit workspace as a 320 m x 320 m x 60 m field, one step every 0.5 s.
unit_m: 20.0          # 1 mission unit = 20 m: the workspace is 320 m x 320 m with a 60 m ceiling, the altitude layers 1.0-2.5 units are 20-50 m, a field a small team covers in one sortie
step_s: 0.5           # 1 step = 0.5 s: the paper's 0.13 units/step is 5.2 m/s (close to PX4's MPC_XY_CRUISE of 5 m/s) and a 700-step episode is 350 s of flight
# The local NED origin is the workspace corner (0, 0) on the ground. Mission x points east and y
# north (as the figures draw them), altitude up: north = y * unit_m, east = x * unit_m, down = -alt * unit_m.
origin:
  lat_deg: 47.397742  # PX4 SITL's default home (Zurich), so ground stations show a familiar place
  lon_deg: 8.545594
  alt_amsl_m: 0.0     # 0 m so MAV_CMD_NAV_TAKEOFF's param7 (AMSL in PX4) reads the same as a height above home, the way pymavlink scripts often send it
