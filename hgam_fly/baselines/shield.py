"""The action shield: fixed last stages behind a learned actor, from what the UAV itself senses.

    shield = Shield.from_profile(profile)                 # steering only: how the actors train
    shield = Shield.from_profile(profile, flight=True)    # + rendezvous, brake, battery hold: how they fly
    headings = shield(obs, actions, role="muav")          # obs (..., D), actions (..., 2)
    headings = shield(obs, actions, "muav", link=link)    # link (..., 3): the team link's state

Stages, in order (each reads only what the UAV itself knows: its observation and, for the first,
the state of its team link, so the flying agent applies the same code as the batched evaluation):

0. **rendezvous** (a team-link failsafe): while the team link is silent, nobody knows where their
   mates are, and a CUAV that goes on looking for the MUAVs it charges flies away from them.
   A CUAV therefore keeps station where it was when the link went silent, and a MUAV below
   ``return_below`` of a full battery flies to the nearest CUAV's last-known position (every
   UAV holds the same last report), hovering ``stop`` units from it; a MUAV within ``near`` of
   that point (the CUAV's charging radius, from a profile) stays there until charged to
   ``charge_to``. The actors fly again as soon as the link
   is back. ``link`` rows are ``[rendezvous, dx, dy]``: 1 while the link is silent and the UAV
   has a rendezvous point, and the offset in units from the UAV to it (a MUAV: that CUAV's
   last-known position, none when no CUAV is known; a CUAV: its own position when the link went
   silent). Without ``link`` the stage does nothing.
1. **steering** (:func:`hgam_fly.baselines.steering.steer`): the actor's heading turned off
   obstacles closer than ``safe`` units, its magnitude kept (hovering stays hovering);
2. **battery hold** (MUAVs): below ``hold_below`` of a full battery the MUAV hovers where it is
   and waits for a charger. In the mission world hovering spends no flight energy, so the
   battery cannot run dry; a CUAV that reaches it recharges it and the actor takes over again.
3. **brake**: every laser that sees something gives a surface point; the step the heading asks
   for (``step_fraction(|a|) * step_length``) is tried whole, then at 1/2 and 1/4, and the first
   whose end keeps every such point farther than ``radius + margin`` from the UAV's centre is
   flown; if none does, the UAV hovers. Steering alone leaves the UAV to be squeezed between two
   surfaces (a wall and a box, a corridor narrower than its repulsion): the brake is what keeps
   it from touching either. With ``back_off``, a hover (asked for or braked to) whose own point
   is already inside that margin, because a wind drifted the UAV there or an obstacle appeared
   beside it, flies the step out instead: along one of the beams' directions, whole, 1/2 or
   1/4, the one whose end is farthest from every hit point (out of a corner, that is the
   diagonal; between two walls, along them). A hover stays a hover when no step ends farther
   from them than the hover point. A hovering UAV otherwise drifts with the wind until it
   touches what it hovers beside.

The stages a policy flies with are written in its manifest (``action.shield``, :meth:`to_dict`);
a manifest without ``rendezvous``, ``brake`` or ``battery_hold`` flies without them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hgam_fly.baselines.steering import steer
from hgam_fly.compiling import inner_kernel
from hgam_fly.errors import PolicyError

BRAKE_MARGIN = 0.08       # units of clearance beyond the UAV radius the brake keeps (chosen on validation seeds)
HOLD_BELOW = 0.05         # battery fraction under which a MUAV holds position (chosen on validation seeds)
BRAKE_BACK_OFF = True     # a hover inside the margin steps away (chosen on validation seeds of the windy world)
BRAKE_SCALES = (1.0, 0.5, 0.25)
# the rendezvous stage's battery fractions (chosen on validation seeds of the blackout world:
# docs/learning.md); a MUAV stays while within the CUAV's charging radius of the rendezvous point
# and hovers RENDEZVOUS_STOP_INSIDE units inside it
RENDEZVOUS = {"return_below": 0.3, "charge_to": 0.95}
RENDEZVOUS_STOP_INSIDE = 0.4
RENDEZVOUS_AT = ("near", "stop")
STAGES = ("flight", "steering")   # what an exported policy flies with: every stage, or the steering alone


@inner_kernel
def _clearance_after(mx, my, ranges_k, dirs, view):
    """The squared distance from the end of a move (mx, my) to the closest laser hit point of one
    row (ranges_k (N,) in units); inf when no beam sees anything."""
    best = np.inf
    for b in range(ranges_k.shape[0]):
        r = ranges_k[b]
        if r >= view - 1e-6:                    # the beam sees nothing within the view range
            continue
        hx, hy = r * dirs[b, 0] - mx, r * dirs[b, 1] - my
        best = min(best, hx * hx + hy * hy)
    return best


@njit(cache=True)
def _brake_rows(actions, ranges, dirs, view, radius, step, hover, full, margin, back_off, out):
    """The brake of the module docstring for K rows: actions (K, 2), ranges (K, N) in units,
    dirs (N, 2) beam unit vectors, ``back_off`` whether a hover inside the margin backs off;
    writes out (K, 2)."""
    keep2 = (radius + margin) * (radius + margin)
    for k in range(actions.shape[0]):
        ax, ay = actions[k, 0], actions[k, 1]
        norm = math.sqrt(ax * ax + ay * ay)
        frac = min(max((norm - hover) / (full - hover), 0.0), 1.0)
        out[k, 0] = ax
        out[k, 1] = ay
        flown = False
        if frac > 0.0:
            ux, uy = ax / norm, ay / norm
            for scale in BRAKE_SCALES:
                f = frac * scale
                if _clearance_after(ux * f * step, uy * f * step, ranges[k], dirs, view) > keep2:
                    if scale < 1.0:             # the action norm whose step is f of a full one
                        n_new = hover + f * (full - hover)
                        out[k, 0] = ux * n_new
                        out[k, 1] = uy * n_new
                    flown = True
                    break
            if not flown:
                out[k, 0] = 0.0
                out[k, 1] = 0.0
        if flown or not back_off:
            continue
        best = _clearance_after(0.0, 0.0, ranges[k], dirs, view)
        if best > keep2:
            continue
        # hovering inside the margin: the step out (along a beam's direction, whole, 1/2 or 1/4)
        # whose end is farthest from every hit point, if farther than the hover point itself
        for j in range(dirs.shape[0]):
            for scale in BRAKE_SCALES:
                gap = _clearance_after(-dirs[j, 0] * scale * step, -dirs[j, 1] * scale * step, ranges[k], dirs, view)
                if gap > best:
                    best = gap
                    n_new = hover + scale * (full - hover)
                    out[k, 0] = -dirs[j, 0] * n_new
                    out[k, 1] = -dirs[j, 1] * n_new


BRAKE_KEYS = ("radius", "step_length", "hover_below_norm", "full_step_norm", "margin")
RAMP_KEYS = ("step_length", "hover_below_norm", "full_step_norm")
RENDEZVOUS_KEYS = (*RAMP_KEYS, *RENDEZVOUS, *RENDEZVOUS_AT, "energy_at")


def heading_to(offset: np.ndarray, stop: float | np.ndarray, step: float, hover: float, full: float) -> np.ndarray:
    """Actions (..., 2) that fly towards ``offset`` (..., 2) units and stop ``stop`` units short
    of it: a full step while farther than a step, then the action norm whose step ends there
    (the kinematic ramp: no step below ``hover``, a full one from ``full``); a hover once there."""
    dist = np.linalg.norm(offset, axis=-1, keepdims=True)
    frac = np.clip((dist - stop) / step, 0.0, 1.0)
    norm = np.where(frac > 0.0, hover + frac * (full - hover), 0.0)
    return offset / np.maximum(dist, 1e-12) * norm


def _require(stage: dict | None, keys: tuple[str, ...], name: str) -> None:
    """PolicyError naming what a manifest's ``action.shield.<name>`` lacks."""
    if stage is None:
        return
    missing = [k for k in keys if k not in stage]
    if missing:
        raise PolicyError(f"action.shield.{name} in the manifest lacks {', '.join(missing)}; re-export the "
                          "policy with `hgam-fly export`.")


class Shield:
    """The stages of the module docstring. ``brake``: None or a dict with ``radius``,
    ``step_length``, ``hover_below_norm``, ``full_step_norm`` (the profile's ``uav`` block) and
    ``margin``; ``battery_hold``: None or ``{"below": fraction, "energy_at": index}``, the index
    of the remaining-energy feature in the MUAV observation; ``rendezvous``: None or a dict with the
    kinematic ramp (``step_length``, ``hover_below_norm``, ``full_step_norm``), ``return_below`` and
    ``charge_to`` (battery fractions), ``near`` and ``stop`` (units) and ``energy_at``."""

    def __init__(self, laser_beams: int, view_range: float, safe: float, brake: dict | None = None,
                 battery_hold: dict | None = None, rendezvous: dict | None = None):
        from hgam_fly.world.geometry import beam_directions

        self.beams = int(laser_beams)
        self.view = float(view_range)
        self.safe = float(safe)
        self.dirs = beam_directions(self.beams)
        _require(brake, BRAKE_KEYS, "brake")
        _require(battery_hold, ("below", "energy_at"), "battery_hold")
        _require(rendezvous, RENDEZVOUS_KEYS, "rendezvous")
        self.rendezvous = None if rendezvous is None else {k: float(rendezvous[k]) for k in RENDEZVOUS_KEYS}
        self.brake = None if brake is None else {k: float(brake[k]) for k in BRAKE_KEYS}
        self.back_off = brake is not None and bool(brake.get("back_off", False))
        self.hold = None if battery_hold is None else (float(battery_hold["below"]), int(battery_hold["energy_at"]))

    @classmethod
    def from_profile(cls, profile, flight: bool = False) -> Shield:
        """Steering for ``profile``; with ``flight``, the rendezvous, the brake and the battery hold too."""
        brake = hold = rendezvous = None
        if flight:
            from hgam_fly.world.observation import observation_specs

            u = profile.uav
            brake = {"radius": u.radius, "step_length": u.step_length, "hover_below_norm": u.hover_below_norm,
                     "full_step_norm": u.full_step_norm, "margin": BRAKE_MARGIN, "back_off": BRAKE_BACK_OFF}
            energy_at = observation_specs(profile)["muav"].offset("energy")
            hold = {"below": HOLD_BELOW, "energy_at": energy_at}
            reach = profile.cuav.charging_radius
            rendezvous = {**{k: brake[k] for k in RAMP_KEYS}, **RENDEZVOUS, "near": reach,
                          "stop": reach - RENDEZVOUS_STOP_INSIDE, "energy_at": energy_at}
        return cls(profile.sensors.laser_beams, profile.view_range, 2.5 * profile.uav.radius + profile.uav.step_length,
                   brake, hold, rendezvous)

    @classmethod
    def from_dict(cls, d: dict) -> Shield:
        return cls(d["laser_beams"], d["view_range"], d["safe"], d.get("brake"), d.get("battery_hold"),
                   d.get("rendezvous"))

    def to_dict(self) -> dict:
        d = {"laser_beams": self.beams, "view_range": self.view, "safe": self.safe,
             "meaning": "heading = steer(actor heading, laser ranges) * min(|actor heading|, 1): the actor's "
                        "heading turned off obstacles closer than `safe` units, its magnitude kept"}
        if self.hold is not None:
            d["battery_hold"] = {"below": self.hold[0], "energy_at": self.hold[1],
                                 "meaning": "a MUAV whose observation[energy_at] (remaining / battery_max) is "
                                            "below `below` hovers"}
        if self.rendezvous is not None:
            d["rendezvous"] = {**{k: (int(v) if k == "energy_at" else v) for k, v in self.rendezvous.items()},
                               "meaning": "while the team link is silent a CUAV keeps station where it was when it "
                                          "went silent; a MUAV whose observation[energy_at] is below `return_below` "
                                          "flies to the nearest CUAV's last-known position and hovers `stop` units "
                                          "from it, and one within `near` of it stays until charged to `charge_to`"}
        if self.brake is not None:
            d["brake"] = {**self.brake, "meaning": "the step is shortened to 1/2, 1/4 or hover until its end keeps "
                                                   "every laser hit point farther than radius + margin"}
            if self.back_off:
                d["brake"]["back_off"] = True
                d["brake"]["meaning"] += ("; a hover that is itself inside that margin flies the step (along a "
                                          "beam's direction, whole, 1/2 or 1/4) whose end is farthest from every "
                                          "hit point, if farther than the hover point")
        return d

    def __call__(self, obs: np.ndarray, actions: np.ndarray, role: str = "muav",
                 link: np.ndarray | None = None) -> np.ndarray:
        if self.rendezvous is not None and link is not None:
            link = np.asarray(link, np.float64).reshape(*np.shape(actions)[:-1], 3)
            actions = self._rendezvous(obs, actions, role, link)
        ranges = obs[..., : self.beams] * self.view
        mag = np.minimum(np.linalg.norm(actions, axis=-1, keepdims=True), 1.0)
        out = steer(actions, ranges, self.dirs, self.safe) * mag
        if self.hold is not None and role == "muav":
            out = np.where(obs[..., self.hold[1], None] < self.hold[0], 0.0, out)
        if self.brake is not None:
            b = self.brake
            lead = out.shape[:-1]
            rows = np.ascontiguousarray(out.reshape(-1, 2), np.float64)
            braked = np.empty_like(rows)
            _brake_rows(rows, np.ascontiguousarray(ranges.reshape(-1, self.beams), np.float64), self.dirs, self.view,
                        b["radius"], b["step_length"], b["hover_below_norm"], b["full_step_norm"], b["margin"],
                        self.back_off, braked)
            out = braked.reshape(*lead, 2)
        return out

    def _rendezvous(self, obs: np.ndarray, actions: np.ndarray, role: str, link: np.ndarray) -> np.ndarray:
        """Stage 0 of the module docstring: the rows whose link is silent fly to their rendezvous point."""
        silent = link[..., 0] > 0.5
        if not silent.any():
            return actions
        r = self.rendezvous
        offset = link[..., 1:3]
        if role == "cuav":
            go, stop = silent, 0.0
        else:
            batt = obs[..., int(r["energy_at"])]
            near = np.linalg.norm(offset, axis=-1) < r["near"]
            go = silent & ((batt < r["return_below"]) | (near & (batt < r["charge_to"])))
            stop = r["stop"]
        heading = heading_to(offset, stop, r["step_length"], r["hover_below_norm"], r["full_step_norm"])
        return np.where(go[..., None], heading, actions)

    def team(self, obs, actions: np.ndarray) -> np.ndarray:
        """Shield a whole team's actions (B, U, 2) from an env Observation (MUAVs first; its
        ``link``, when it has one, for the rendezvous)."""
        m = obs.muav.shape[1]
        link = getattr(obs, "link", None)
        out = np.empty_like(actions, dtype=np.float64)
        out[:, :m] = self(obs.muav, actions[:, :m], "muav", None if link is None else link[:, :m])
        if actions.shape[1] > m:
            out[:, m:] = self(obs.cuav, actions[:, m:], "cuav", None if link is None else link[:, m:])
        return out


__all__ = ["BRAKE_BACK_OFF", "BRAKE_MARGIN", "HOLD_BELOW", "RENDEZVOUS", "RENDEZVOUS_STOP_INSIDE", "STAGES", "Shield",
           "heading_to"]
