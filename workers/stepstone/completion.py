"""Task completion: did the motion do the task, with an honest body? Checked once, here,
for every task and character, from what the kernel recorded (`characters.kernel`).

The rules, in the order a failure is reported:
1. the run itself: it did not fall, stall, leave the course or diverge; no joint
   carried more than its limit, stop included (OVERLOADED); no body but the feet
   (and the hands where the task pushes) pressed on the scene beyond the task's
   impulse bound (BRACED), where the legs collide (`tasks.base.Physics.leg_contacts`)
   a leg's push on the other leg counted alike (a gait whose legs knock is clumsy, a
   leg resting on the other is bracing), a foot's on the other foot included (a foot
   standing on the other is held up by something that is not the ground); the run
   finished its window in time;
2. no sinking: the deepest penetration of any contact is at most `MAX_PENETRATION_M`;
3. walking: every scored footfall lands at least `MIN_STRIDE_SHARE` of the nominal
   stride ahead of the previous footfall of the same foot (no stepping in place or
   backwards), and the mean forward speed over the scored steps is at least
   `MIN_SPEED_SHARE` of the nominal walk's (both measured at run time from the
   character's nominal walk on flat ground, see docs/measurements.md#nominal-walks;
   on an incline both count along the slope);
4. the task's region (`Goal`): the feet get into it within the first
   `enter_by + 1` scored footfalls ("onto the step", "beyond the sill", "onto the
   incline", "onto the ice"), every later footfall lands in it, at least
   `n_region` footfalls land in it, covering `region_m` (along the ground); on an
   incline each footfall lands higher than the last; a swing foot that never
   passed the edge fails (its height is not made up);
5. the obstacle (STEPOVER): no footfall on the sill, and the walker's contact
   with it (any body, feet included, any direction) totals at most
   `max_obstacle_load_ns`; on STEPUP no footfall before the step top lands off
   the floor (on the riser);
6. the prop (PUSH): the box moves at least `prop_travel_m`, and the walker's
   bodies other than the hands (feet included) deliver at most
   `max_prop_other_share` of its horizontal impulse on the box;
7. per step: no contact sinks deeper than `MAX_PENETRATION_M`; no stance foot
   slides farther than the task's `max_slip_m` from where it touched down.

A window counts only if the run then reaches the next footfall: its last
landing is held.

"Walks on": a run evaluated with extra footfalls (`Candidate.extra_footfalls`)
goes on past the window; the footfalls after it that keep rules 3-5 and 7 before
the first that does not (or the run's end) are counted.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from stepstone.characters import kernel as kn

WALK_ON_FOOTFALLS = 20  # footfalls past the scored window a controller must keep walking
MAX_PENETRATION_M = 0.01
MIN_STRIDE_SHARE = 0.25
MIN_SPEED_SHARE = 0.25
RISE_MIN_M = 0.05  # on an incline, each footfall at least this much farther up the slope
Z_TOL_M = 0.03  # a footfall on the step top lands within this of the flat-ground landing height + gamma
_FOOT_ON_FOOT = "foot_on_foot"  # the braced contributor that is one foot standing on the other
_FLUSH_M = 1e-3  # a sill this low is floor: the obstacle rules start above it


@dataclasses.dataclass(frozen=True)
class Goal:
    """What completing a task means; see the module's rules 4-6."""

    region: str = ""  # where the footfalls must land ("onto the step"); "" for anywhere
    missing: str = ""  # the reason when the feet never get there (default "did not get <region>")
    enter_by: int = 1  # the first footfall in the region is scored footfall 0..enter_by
    n_region: int = 8
    region_m: float = 0.0  # distance covered in the region, along the ground
    heel_margin_m: float = 0.0  # the heel may stop this far short of the region's start
    on_top: bool = False  # the footfall lands at the step's height (STEPUP)
    rising: bool = False  # each footfall higher than the last (HILL)
    edge_heights: int = 0  # scored footfalls whose swing height at the edge is scored
    obstacle_width_m: float = 0.0  # a sill of this width at the region's start (STEPOVER)
    max_obstacle_load_ns: float = math.inf
    prop_joint: str = ""  # the prop's slide joint along x (PUSH)
    prop_travel_m: float = 0.0
    max_prop_other_share: float = 1.0  # of the walker's horizontal impulse on the prop, not by the hands
    min_speed_m_s: float = 0.0  # the task's own floor on the mean speed (beside MIN_SPEED_SHARE's)
    max_slip_m: float = math.inf  # a stance foot sliding farther from its touch-down has lost its footing

    @property
    def hands_free(self) -> bool:
        """The hands may touch the scene (they push the prop)."""
        return bool(self.prop_joint)

    def public(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items() if v not in ("", math.inf)}


@dataclasses.dataclass(frozen=True)
class Scene:
    """The geometry the checks need, for one candidate."""

    region_x: float  # x where the task's region starts (-inf: anywhere)
    gamma: float = 0.0  # the task's gamma (the step's or the sill's height in m)
    slope_rad: float = 0.0  # the incline (HILL)
    left_start_x: float = 0.0  # the left foot's x at the start (the right foot's is 0)
    nominal_stride_m: float = 0.0
    nominal_speed_m_s: float = 0.0
    flat_land_z_m: float = 0.0  # a footfall's recorded z on flat ground
    foot_half_m: float = 0.11


@dataclasses.dataclass(frozen=True)
class Check:
    passed: bool
    reason: str | None
    measures: dict
    walked_on: int | None = None  # footfalls past the window that kept the rules (when asked)


def region_centre_x(goal: Goal, scene: Scene) -> float:
    """The foot centre's x from which a footfall counts as in the region (the kernel's P_REGION_X)."""
    if not math.isfinite(scene.region_x):
        return -1e9
    return scene.region_x + goal.obstacle_width_m + scene.foot_half_m - goal.heel_margin_m


def _progress(goal: Goal, scene: Scene, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Distance along the ground: x on the flat, along the slope on an incline (for a point on
    the incline (x - x0) cos a + (z - z0) sin a is its distance from the incline's foot)."""
    a = scene.slope_rad
    if a == 0.0:
        return np.asarray(x, dtype=float)
    x0 = scene.region_x
    along = (x - x0) * math.cos(a) + (z - scene.flat_land_z_m) * math.sin(a)
    return np.where(x >= x0, along + x0, x)  # before the incline, plain x


def _in_region(goal: Goal, scene: Scene, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    inside = x >= region_centre_x(goal, scene) - 1e-9
    if goal.on_top:
        inside &= np.abs(z - (scene.flat_land_z_m + scene.gamma)) <= Z_TOL_M
    return inside


def _footfall_rules(goal: Goal, scene: Scene, rec: np.ndarray, progress: np.ndarray, prev_same: np.ndarray,
                    i: int, first_in: int | None, k0: int) -> str | None:
    """Rules 3-5 for footfall i alone (stride, staying in the region, rising, the sill). Strides
    and progress count along the ground (along the slope on an incline)."""
    x, z = rec[:, kn.R_LAND_X], rec[:, kn.R_LAND_Z]
    if rec[i, kn.R_PEN] > MAX_PENETRATION_M:
        return f"sank {1000 * rec[i, kn.R_PEN]:.0f} mm into the scene (step {i - k0})"
    if rec[i, kn.R_SLIP] > goal.max_slip_m:
        return f"slipped (a stance foot slid {rec[i, kn.R_SLIP]:.3f} m, step {i - k0})"
    stride = float(progress[i] - prev_same[i])
    if stride < MIN_STRIDE_SHARE * scene.nominal_stride_m:
        word = "stepped backwards" if stride < 0 else "stepped in place"
        return f"{word} (footfall {i - k0}: a stride of {stride:.2f} m)"
    if goal.obstacle_width_m > 0 and scene.gamma > _FLUSH_M:
        lo, hi = scene.region_x, scene.region_x + goal.obstacle_width_m
        if x[i] + scene.foot_half_m > lo and x[i] - scene.foot_half_m < hi:
            return f"footfall on the sill (footfall {i - k0})"
    if goal.region and first_in is not None and i > first_in:
        if not _in_region(goal, scene, x[i:i + 1], z[i:i + 1])[0]:
            return f"footfall {i - k0} not {goal.region}"
        if goal.rising:
            if progress[i] - progress[i - 1] < RISE_MIN_M:
                return f"did not climb (footfall {i - k0} no higher than the last)"
    return None


def check(goal: Goal, scene: Scene, *, status: int, rec: np.ndarray, k0: int, steps: int, window_end: int,
          fail_t: float, fail_what: int, summary: np.ndarray, joints: list[str], prop_travel_m: float,
          n_extra: int, limits: list[float] | None = None) -> Check:
    """The completion check of one run (see the module's rules)."""
    measures = _measures(summary, joints, prop_travel_m, goal)
    # the window is done when the run reached the footfall after its last one (the settle)
    window_done = window_end >= 0 and steps > window_end and (status == kn.DONE
                                                              or fail_t > rec[window_end, kn.R_TIME])
    x, z, t = rec[:, kn.R_LAND_X], rec[:, kn.R_LAND_Z], rec[:, kn.R_TIME]
    p = _progress(goal, scene, x, z)
    start = _progress(goal, scene, np.array([scene.left_start_x, 0.0]), np.full(2, scene.flat_land_z_m))
    prev_same = np.concatenate([start, p[:-2]])  # footfall 0 is the left foot's
    # the scored footfalls, or those the run made before it failed: a rule they broke is the
    # cause to report (it stepped backwards, then stalled), before the run's own end
    window = range(k0, window_end) if window_done else range(max(k0, 0), steps if k0 >= 0 else 0)
    inside = _in_region(goal, scene, x, z)
    first_in = next((i for i in window if inside[i]), None) if goal.region else k0
    if goal.region and (first_in - k0 if first_in is not None else len(window) - 1) > goal.enter_by:
        return Check(False, goal.missing or f"did not get {goal.region}", measures)
    if goal.on_top:  # before the first footfall on the step, the feet stay on the floor (not on the riser)
        for i in range(k0, first_in if first_in is not None else k0):
            if abs(z[i] - scene.flat_land_z_m) > Z_TOL_M:
                return Check(False, f"footfall on the riser (footfall {i - k0}, at {z[i]:.2f} m)", measures)
    for i in window:
        reason = _footfall_rules(goal, scene, rec, p, prev_same, i, first_in, k0)
        if reason:
            return Check(False, reason, measures)
    if not window_done:
        return Check(False, _status_reason(status, fail_what, summary, joints, limits), measures)
    before = float(rec[:k0, kn.R_PEN].max()) if k0 > 0 else 0.0
    if before > MAX_PENETRATION_M:
        return Check(False, f"sank {1000 * before:.0f} mm into the scene", measures)
    for i in range(k0, min(k0 + goal.edge_heights, window_end)):
        if not math.isfinite(rec[i, kn.R_H_EDGE]):
            return Check(False, f"a swing foot never passed the edge (footfall {i - k0})", measures)
    a, b = k0 - 1, window_end - 1
    speed = (p[b] - p[a]) / (t[b] - t[a]) if t[b] > t[a] else 0.0
    measures["speed_m_s"] = float(speed)
    if speed < max(MIN_SPEED_SHARE * scene.nominal_speed_m_s, goal.min_speed_m_s):
        return Check(False, f"stopped walking forward (mean speed {speed:.2f} m/s)", measures)
    if goal.region:
        n_in = int(inside[first_in:window_end].sum())
        covered = float(p[window_end - 1] - p[first_in])
        measures.update(footfalls_in_region=n_in, region_covered_m=covered)
        if n_in < goal.n_region:
            return Check(False, f"only {n_in} footfalls {goal.region}", measures)
        if covered < goal.region_m - 1e-9:
            return Check(False, f"covered only {covered:.2f} m {goal.region}", measures)
    if scene.gamma > _FLUSH_M and measures.get("obstacle_load_ns", 0.0) > goal.max_obstacle_load_ns:
        return Check(False, f"the sill was stood or pushed on ({measures['obstacle_load_ns']:.1f} N·s)", measures)
    if goal.prop_joint:
        if prop_travel_m < goal.prop_travel_m:
            return Check(False, f"the box moved only {prop_travel_m:.2f} m", measures)
        share = measures["prop_other_share"]
        if share > goal.max_prop_other_share:
            return Check(False, f"box pushed by other bodies than the hands ({100 * share:.0f} % of the push)",
                         measures)
    walked = None
    if n_extra > 0:
        walked = 0
        for i in range(window_end, min(steps, window_end + n_extra)):
            why = _footfall_rules(goal, scene, rec, p, prev_same, i, first_in, k0)
            if why:
                measures["walk_on_stopped"] = why
                break
            walked += 1
        else:
            if walked < n_extra:
                measures["walk_on_stopped"] = _status_reason(status, fail_what, summary, joints, limits)
    return Check(True, None, measures, walked)


def _measures(summary: np.ndarray, joints: list[str], prop_travel_m: float, goal: Goal) -> dict:
    bodies = {b: float(summary[kn.S_BODY + i]) for i, b in enumerate(kn.BODIES) if summary[kn.S_BODY + i] > 0}
    if summary[kn.S_FEET] > 0:  # a foot on the other foot braces like any non-foot body (kernel._watch)
        bodies[_FOOT_ON_FOOT] = float(summary[kn.S_FEET])
    braced = {b: v for b, v in bodies.items() if not (goal.hands_free and b in kn.HANDS)}
    loads = summary[kn.S_LOAD_PEAK:kn.S_LOAD_PEAK + len(joints)]
    out = {"max_penetration_m": float(summary[kn.S_MAX_PEN]),
           "nonfoot_impulse_ns": float(sum(braced.values())), "contact_impulse_ns": bodies,
           "legs_impulse_ns": float(summary[kn.S_LEGS]), "feet_impulse_ns": float(summary[kn.S_FEET]),
           "worst_body": max(braced, key=braced.get).replace("_", " ") if braced else None}
    if len(joints):
        out["joint_nm"] = {name: float(v) for name, v in zip(joints, loads, strict=True)}
        out["stop_nm"] = {name: float(summary[kn.S_STOP_PEAK + i]) for i, name in enumerate(joints)}
        j = int(np.argmax(loads))
        out.update(worst_joint=joints[j], worst_joint_nm=float(loads[j]),
                   worst_stop_nm=float(summary[kn.S_STOP_PEAK + j]),
                   worst_stop_any_nm=float(summary[kn.S_STOP_PEAK:kn.S_STOP_PEAK + len(joints)].max()))
    if goal.obstacle_width_m:
        out["obstacle_load_ns"] = float(summary[kn.S_OBSTACLE])
    if goal.prop_joint:
        total, hands = summary[kn.S_OBSTACLE_X], summary[kn.S_PROP_HANDS_X]
        out.update(prop_travel_m=float(prop_travel_m),
                   prop_other_share=float(max(0.0, 1.0 - hands / total)) if total > 0 else 0.0)
    return out


def _status_reason(status: int, fail_what: int, summary: np.ndarray, joints: list[str],
                   limits: list[float] | None = None) -> str:
    if status == kn.OVERLOADED and 0 <= fail_what < len(joints):
        name = joints[fail_what].replace("_", " ")
        stop = summary[kn.S_STOP_FILT + fail_what]
        total = summary[kn.S_LOAD_FILT + fail_what]
        limit = f" {limits[fail_what]:.0f} N·m" if limits else ""
        return (f"the {name} and its stop carried {total:.1f} N·m (the stop {stop:.1f}), over the joint's"
                f"{limit} limit")
    if status == kn.BRACED and fail_what == kn.BRACED_FOOT_ON_FOOT:
        return f"a foot stood on the other foot ({summary[kn.S_FEET]:.1f} N·s)"
    if status == kn.BRACED and 0 <= fail_what < kn.N_BODIES:
        body = kn.BODIES[fail_what].replace("_", " ")
        legs = summary[kn.S_LEGS]
        if legs > 0:  # the legs collide: a leg's contact may be with the other leg
            return (f"the {body} pressed on the scene or the other leg ({summary[kn.S_BODY + fail_what]:.1f} N·s;"
                    f" the legs on each other {legs:.1f} N·s)")
        return f"the {body} pressed on the scene ({summary[kn.S_BODY + fail_what]:.1f} N·s)"
    if status == kn.DONE:
        return "did not finish the scored window"
    return kn.STATUS_REASON.get(status) or "stalled"
