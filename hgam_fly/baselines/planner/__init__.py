"""The pre-planned baseline ``planner``: plan the whole mission once from the initial layout, then fly it.

The paper argues that pre-planned routes lose to a learned policy. This is the strongest
pre-planned mission we could make, so that the comparison measures that claim rather than a
straw man. At ``reset`` it reads each world's initial layout from ``env.state`` (privileged: the
PoIs and their data, the obstacles, the start positions) and plans, per world:

1. **Map.** Obstacles are kept ``clearance`` away (and, only where nothing roomier exists,
   ``tight`` away; a UAV collides at its radius). Legs are straight where they keep that
   clearance, otherwise shortest paths over a visibility graph of corner nodes around each
   obstacle (boxes grown by the clearance, cylinders as octagons around the grown circle; one
   ring per clearance, tight edges counted ``1 + tight_penalty`` times longer).
2. **Stops** (set cover by sensing disks). Candidates are a grid and the PoIs themselves; a stop
   covers the PoIs within ``sensing_radius - step_length`` of it (a UAV halts within half a step
   of a stop, so they are all in range while it hovers). Greedy set cover (most new PoIs first,
   the most central among equals) with roomy candidates, then tight ones, then tight ones
   reaching out to the sensing radius less the arrival tolerance. A stop the map cannot route to
   from the base is dropped and the cover redone; a PoI that no safe position senses is left out
   (``skipped_pois``; about 3 in 10 000).
3. **Tour, split, order.** One closed tour from the base (the MUAVs' mean start) through every
   stop on geodesic distances: nearest neighbour, then 2-opt and Or-opt. It is cut in two where
   the estimated workloads (flight steps plus ``ceil(data / collect_rate)`` hover steps) balance:
   one MUAV flies the first part forwards, the other the rest backwards. Each part is re-ordered
   by 2-opt / Or-opt as an open path from its MUAV's start; each stop slides towards the line
   between its neighbours as far as its PoIs stay covered; legs that would cross an inflated
   obstacle get the graph's corners as waypoints. The cut then moves one stop at a time towards
   the MUAV that finishes first, as long as the later finish of the rehearsed flights (below)
   comes earlier.
4. **Rehearsal and schedule.** The planned flights are simulated forward with the world's own
   rules (:func:`~hgam_fly.world.rules.collect`, :func:`~hgam_fly.world.rules.charge_targets`,
   :func:`~hgam_fly.world.rules.apply_energy`): each MUAV flies its legs (collecting whatever is
   in range on the way) and, at a stop, hovers while a planned PoI in range still holds data;
   that fixes each stop's hover time (``dwell``) and predicts every battery at every step. The
   rehearsed CUAV serves the MUAV with the lowest predicted battery, switching only when
   another's is ``hysteresis`` battery units lower or the served one is full (switching costs
   flight); should a battery still run dry, the schedule is made again with less hysteresis,
   down to none. That gives the time-indexed schedule: which MUAV each CUAV serves at each step
   (``cuav_target``; as slots ``(cuav, start, end, muav)``, one MUAV at a time).

During the episode it executes the plan and never replans: each MUAV flies its waypoints and
hovers the planned number of steps at each stop; the CUAV flies, in each slot, towards the
current position of the slot's MUAV (shared over the team radio, as in the paper) along the
known map, and hovers within ``cuav_hover_fraction`` of its charging radius. When the world
changes the plan stays as it was: new PoIs are collected only where a route happens to pass them;
a lost MUAV's waypoints are left undone (nobody takes them over) and the CUAV idles through its
slots. What stays reactive is what any real vehicle has:

- obstacle avoidance: :func:`~hgam_fly.baselines.steering.steer` on the laser beams that see
  something the known map does not explain (an obstacle that appeared), on all beams while that
  lasts, and on any beam shorter than ``hard_range``; then a safety filter (:func:`~.execution.certify`)
  that turns, or hovers, rather than let the next position come within ``min_clear`` of the
  known map or of an unexplained laser return;
- a waypoint timeout: a waypoint not reached within ``timeout_factor`` x its planned leg time plus
  ``timeout_steps`` is skipped, so that one swallowed by a new obstacle does not hold a MUAV.

Assumptions: the kinematic model (every step flies exactly ``step_length``) and deterministic
rules, so that the rehearsal predicts a nominal episode step for step; UAVs fly on distinct
layers and cannot collide with one another; the team radio gives the CUAV every MUAV's position
and tells the team when a MUAV is lost.

Arrays: ``B`` worlds, ``M`` MUAVs, ``C`` CUAVs, ``U = M + C``, ``W`` waypoint slots, ``T`` the
step horizon, ``N`` navigation nodes; positions ``(x, y)`` in mission units.

One module per stage: ``navmap`` (1), ``stops`` (2), ``tours`` (3), ``execution`` (4 and the flight);
``plan`` holds :class:`MissionPlanner`, which runs them, and ``policy`` the policy that flies the plan.
"""

from hgam_fly.baselines.planner.plan import MissionPlan, MissionPlanner
from hgam_fly.baselines.planner.policy import PlannerPolicy

__all__ = ["MissionPlan", "MissionPlanner", "PlannerPolicy"]
