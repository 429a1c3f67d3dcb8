# paper-2m1c made denser: twice the PoIs and twice the obstacles in the same workspace, local view.
# Values marked (paper) are the paper's; the rest the paper leaves open and are chosen here,
# each with its reason. Units: mission units (the workspace is 16 x 16 x 3), steps, battery units
# (a full battery is battery_max), data units (a PoI holds up to 1).
name: paper-2m1c-dense
description: paper-2m1c with 200 PoIs and 12 obstacles in the same 16 x 16 x 3 workspace, local view.
team: 2m1c                         # (paper) 2 MUAVs, 1 CUAV
world:
  size: [16.0, 16.0, 3.0]          # (paper) continuous workspace
  max_steps: 700                   # (paper) episode horizon
  altitude: [1.0, 2.5]             # UAVs fly on distinct layers spread evenly in this band (paper: "different horizontal altitudes")
  start_region: [0.5, 0.5, 2.5, 2.5]  # the team takes off from a base in one corner (paper Fig. 5 marks the start positions together)
uav:
  radius: 0.2                      # (paper) UAV radius
  step_length: 0.13                # (paper) distance flown per step
  hover_below_norm: 0.05           # actions with |a| below this hold position (a zero action hovers)
  full_step_norm: 0.5              # |a| at or above this flies the full step_length (the paper's fixed step); between the two the step grows linearly, so "how far" is a smooth function of the action and a gradient-trained actor can learn to slow down and hover over PoIs
  view_range: 4.0                  # (paper) field of view for local observations
muav:
  sensing_radius: 1.0              # (paper)
cuav:
  charging_radius: 1.5             # (paper)
  charge_per_step: 0.4             # e0. A flying, collecting MUAV uses ~0.25 per step (below), so one CUAV at 0.4 can keep two MUAVs alive only by sharing its time between them: charging must be planned, as in the paper
pois:
  count: 200                       # twice the paper's 100: more data than one battery each can fly to
  radius: 0.1                      # (paper) drawn size only; collection uses the sensing radius
  data: [0.0, 1.0]                 # (paper) initial data ~ U[0, 1]
  collect_rate: 0.2                # (paper) data per step per PoI, shared by the MUAVs in range
  clearance: 0.3                   # PoIs keep this far from obstacle surfaces so each can be sensed from free space
energy:
  battery_max: 100.0               # one full battery (Emax); the scale is arbitrary, energy metrics are ratios
  battery_initial: 100.0           # (paper) MUAVs start full: "holds a maximum battery level Er0"
  beta: 0.5                        # energy per data unit collected
  kappa: 1.8                       # energy per unit flown. Full-speed flight costs 1.8 * 0.13 = 0.234 per step and typical collection ~0.02 more, so a full battery lasts ~390-420 steps: over half the 700-step horizon but not all of it ("one battery alone cannot finish the mission")
obstacles:
  cylinders: {count: 6, radius: [0.5, 1.2]}    # twice the paper's: tall round obstacles (trees, towers)
  boxes: {count: 6, half_size: [0.4, 1.5]}     # twice the paper's: axis-aligned buildings
  clearance_from_start: 1.5        # no obstacle within this distance of a start position
  spacing: 0.8                     # obstacles leave corridors wider than a UAV (2 x 0.2) with margin
sensors:
  laser_beams: 16                  # 16 beams every 22.5 degrees: a 0.5-unit-wide obstacle at the view range still falls between at most two beams
  laser_warning: 0.35              # a beam shorter than the UAV radius plus one step (0.2 + 0.13, rounded up) warns: the next step could be a collision. It costs rewards.laser_warning (2 per step), so a wider band would keep MUAVs off the PoIs near walls and obstacles
observation:
  view: local                      # local: PoIs, lasers and neighbours within uav.view_range; global: the whole workspace
  poi_slots: 8                     # the 8 nearest PoIs with data in view are listed one by one
  neighbour_slots: 2               # every other UAV of a 2m1c team fits
  sectors: 8                       # remaining data in view summed over 8 world-angle sectors: where the data is, beyond the nearest few
  coverage_grid: 8                 # the team's shared memory of where MUAVs have flown, 8 x 8 cells (1 = not yet visited): a memoryless actor cannot otherwise tell explored ground from new ground beyond its view. Built on board from the team's own positions, so it needs nothing a real team lacks
rewards:
  muav:
    w_c: 0.5                       # (paper) collection reward weight
    w_l: 0.02                      # (paper) small movement reward, per full step flown
    w_approach: 0.05               # iota^m: progress towards the nearest PoI with data ("approaching new PoIs"), per full step of progress
    p_idle: 0.05                   # pl^m: a step without collecting
    p_dilemma: 0.2                 # pl^m: a detected rotation loop (paper §5.1)
  cuav:
    w_e: 1.6                       # (paper) charging reward weight
    w_f: 0.5                       # (paper) weight of charged-energy fairness vs remaining-energy fairness in f_t
    w_d: 0.5                       # iota^c distance weight, on distance over the workspace diagonal
    w_u: 0.2                       # iota^c urgency weight on the lowest MUAV's battery deficit (the paper reuses w_e here; see hgam_fly/world/step.py)
    plow: 0.1                      # appendix C base penalty plow
    critical_battery: 0.25         # a MUAV below a quarter of a battery is critical
    critical_factor: 3.0           # plow_t = 3 x plow while some MUAV is critical ("reaches a critical low battery threshold without timely recharging")
  collision: 100.0                 # (paper)
  laser_warning: 2.0               # (paper) laser below threshold
dilemma:
  window: 20                       # a MUAV is in a rotation loop if it comes back closer to where it was 2..20 steps ago than one step of travel: loops up to 2.6 units long (radius ~0.4)
events: []
