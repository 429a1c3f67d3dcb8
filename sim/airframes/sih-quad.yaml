# A 1 kg quadrotor close to PX4's own light simulator (SIH, src/modules/simulation/simulator_sih),
# with PX4 multicopter controller defaults. Values marked (SIH) are SIH's parameter defaults,
# (PX4) are PX4's parameter defaults (docs.px4.io parameter reference); the rest are chosen here,
# each with its reason. Units are in the names (SI, degrees where PX4 uses degrees).
name: sih-quad
description: PX4 SIH-like 1 kg quadrotor (X, 4 x 5 N rotors) with PX4 multicopter position-control defaults.

body:
  mass_kg: 1.0                       # (SIH) SIH_MASS
  inertia_kg_m2: [0.025, 0.025, 0.03]  # (SIH) SIH_IXX, SIH_IYY, SIH_IZZ
  rotors: 4                          # quadrotor in X configuration
  rotor_thrust_max_n: 5.0            # (SIH) SIH_T_MAX per rotor: 20 N in all, a thrust-to-weight ratio of 2.04
  rotor_torque_max_nm: 0.1           # (SIH) SIH_Q_MAX per rotor: sets the yaw authority
  arm_length_m: 0.2                  # (SIH) SIH_L_ROLL / SIH_L_PITCH: sets the roll and pitch authority
  linear_drag_n_per_m_s: 1.0         # (SIH) SIH_KDV, acting on airspeed (velocity minus wind)
  motor_time_constant_s: 0.05        # (SIH) SIH_T_TAU: thrust and body rates follow their commands with this lag

simulation:
  physics_hz: 250                    # (SIH) SIH runs its physics at 250 Hz; so do the position, velocity and attitude loops here
  autopilot_hz: 50                   # commander/navigator logic (modes, failsafes, land detector) runs at 50 Hz: PX4's navigator runs at 20 Hz and commander at 100 Hz; 50 Hz gives 20 ms failsafe resolution. Must divide physics_hz
  gravity_m_s2: 9.80665              # standard gravity (PX4 CONSTANTS_ONE_G)

battery:
  cells: 4                           # a 4S LiPo, the usual pack for a 1 kg quadrotor with 20 N of thrust
  capacity_ah: 5.0                   # 5 Ah: with hover_current_a below, about 28 min of hover, a typical figure for this class; a 700-step mission (350 s at 0.5 s/step) uses a fifth of it, so the sim battery never ends a nominal mission (mission energy is the world's, virtual)
  v_charged_cell_v: 4.05             # (PX4) BAT1_V_CHARGED, per cell
  v_empty_cell_v: 3.6                # (PX4) BAT1_V_EMPTY, per cell
  internal_resistance_ohm: 0.02      # whole pack, ~5 mOhm per cell for a healthy 5 Ah LiPo: ~0.2 V sag at hover
  hover_current_a: 10.0              # current at hover thrust (weight): ~150 W at 15 V, typical for 1 kg on 10-inch props; current scales with thrust^1.5 (momentum theory)
  avionics_current_a: 0.5            # flight controller, GPS, radio and companion computer, drawn armed or not
  initial_fraction: 1.0              # vehicles start with a full pack

emulation:
  takeoff_climb_m: 0.2               # a landed vehicle takes off when its position setpoint is this far above it (PX4's takeoff detection in mc_pos_control is of this size)
  takeoff_climb_rate_m_s: 0.3        # ... or its velocity setpoint climbs faster than this
  geofence_margin_m: 0.5             # a Hold triggered by the geofence stops this far inside the fence, so the vehicle does not sit on the breach line
  max_position_m: 100000.0           # position setpoints beyond 100 km from the origin are rejected as garbage

autopilot:                           # PX4 parameter names; readable and writable over the parameter protocol, per vehicle
  MPC_XY_P: 0.95                     # (PX4) horizontal position P gain, 1/s
  MPC_Z_P: 1.0                       # (PX4) vertical position P gain, 1/s
  MPC_XY_VEL_P_ACC: 1.8              # (PX4) horizontal velocity P, (m/s^2)/(m/s)
  MPC_XY_VEL_I_ACC: 0.4              # (PX4) horizontal velocity I, (m/s^2)/m
  MPC_XY_VEL_D_ACC: 0.2              # (PX4) horizontal velocity D, on the measured acceleration
  MPC_Z_VEL_P_ACC: 4.0               # (PX4) vertical velocity P
  MPC_Z_VEL_I_ACC: 2.0               # (PX4) vertical velocity I
  MPC_Z_VEL_D_ACC: 0.0               # (PX4) vertical velocity D
  MPC_XY_VEL_MAX: 12.0               # (PX4) horizontal speed limit, m/s; offboard velocities above it are rejected. With SIH's drag and a 45 deg tilt the airframe tops out near 9.8 m/s
  MPC_XY_CRUISE: 5.0                 # (PX4) horizontal speed of the auto modes (Hold corrections, Return), m/s
  MPC_Z_VEL_MAX_UP: 3.0              # (PX4) climb rate limit, m/s
  MPC_Z_VEL_MAX_DN: 1.5              # (PX4) descent rate limit, m/s
  MPC_ACC_HOR: 3.0                   # (PX4) horizontal acceleration limit of the velocity reference, m/s^2 (also sizes the braking distance of Hold and of the predictive geofence)
  MPC_ACC_UP_MAX: 4.0                # (PX4) upward acceleration limit of the velocity reference, m/s^2
  MPC_ACC_DOWN_MAX: 3.0              # (PX4) downward acceleration limit of the velocity reference, m/s^2
  MPC_TILTMAX_AIR: 45.0              # (PX4) tilt limit in flight, degrees
  MPC_THR_HOVER: 0.5                 # (PX4) hover thrust; SIH's true hover is 9.81/20 = 0.49. Used as is only with MPC_USE_HTE 0, where the vertical integrator takes up the difference
  MPC_USE_HTE: 1                     # (PX4) the hover thrust estimator replaces MPC_THR_HOVER in flight; it converges within seconds in PX4 and, noise-free here, is taken as converged (weight / full thrust). Without it PX4's horizontal anti-windup misreads the 2% error as saturation and velocity settles 2% low
  MPC_THR_MIN: 0.12                  # (PX4) minimum collective thrust in flight
  MPC_THR_MAX: 1.0                   # (PX4) maximum collective thrust
  MPC_THR_XY_MARG: 0.3               # (PX4) horizontal thrust kept in reserve when the vertical axis saturates
  MPC_TKO_SPEED: 1.5                 # (PX4) takeoff climb rate, m/s
  MPC_LAND_SPEED: 0.7                # (PX4) landing descent rate below MPC_LAND_ALT2, m/s
  MPC_LAND_ALT1: 10.0                # (PX4) above this height land at MPC_Z_VEL_MAX_DN, m
  MPC_LAND_ALT2: 5.0                 # (PX4) below this height land at MPC_LAND_SPEED, m
  MC_ROLL_P: 6.5                     # (PX4) attitude P gain, 1/s: a closed-loop attitude time constant of ~0.15 s
  MC_PITCH_P: 6.5                    # (PX4)
  MC_YAW_P: 2.8                      # (PX4)
  MC_ROLLRATE_MAX: 220.0             # (PX4) body-rate limits, deg/s
  MC_PITCHRATE_MAX: 220.0            # (PX4)
  MC_YAWRATE_MAX: 200.0              # (PX4); offboard yaw rates above it are rejected
  MIS_TAKEOFF_ALT: 2.5               # (PX4) takeoff height when MAV_CMD_NAV_TAKEOFF gives no usable altitude, m
  NAV_ACC_RAD: 2.0                   # acceptance radius of Return's transit, m. PX4's default is 10 m; our PoIs lie tens of metres apart, so 2 m
  NAV_MC_ALT_RAD: 0.8                # (PX4) vertical acceptance radius (takeoff done, Return climb done), m
  RTL_RETURN_ALT: 10.0               # minimum height of Return's transit, m. PX4's 60 m would cross every altitude layer of the paper's world (20-50 m); at 10 m each UAV returns on its own layer
  COM_OF_LOSS_T: 1.0                 # (PX4) offboard setpoints older than this trigger the offboard-loss failsafe (Hold), s
  COM_DISARM_LAND: 2.0               # (PX4) disarm this long after landing, s (Land and Return disarm on touchdown)
  LNDMC_TRIG_TIME: 1.0               # (PX4) ground contact this long counts as landed, s
  BAT_LOW_THR: 0.15                  # (PX4) low-battery warning; arming is refused at or below it
  BAT_CRIT_THR: 0.07                 # (PX4) critical: the COM_LOW_BAT_ACT action (Return)
  BAT_EMERGEN_THR: 0.05              # (PX4) emergency: Land where the vehicle is
  COM_LOW_BAT_ACT: 3                 # (PX4: 0 warn, 2 Land, 3 Return at critical and Land at emergency); 3 so a drained vehicle comes home while it can
  GF_ACTION: 2                       # (PX4: 0 none, 1 warn, 2 Hold, 3 Return, 5 Land) 2 Hold: with the predictive fence the vehicle brakes inside the walls and stays under its agent's control, which can re-enter Offboard and fly back in
  SIM_DRAG_FF: 1.0                   # ours, not PX4: fraction of the airframe's linear drag the velocity loop feeds forward (0..1). PX4 has no drag feed-forward; with SIH's 1 N/(m/s) drag its I gain of 0.4 needs ~8 s to reach 90% of a 5 m/s step, so 1.0 (set 0 for PX4's behaviour)
