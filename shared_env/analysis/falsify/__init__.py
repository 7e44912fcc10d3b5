"""Falsification: search for the operator input and start that bring a filtered robot closest to
(or into) an obstacle.

Property 2 of Ton, Kan & Mehta (2017) promises that no operator input with |u_h| <= U_h drives
the robot into an obstacle. Random inputs rarely test that promise: the dangerous inputs are
structured (a constant deflection held from a head-on approach, a worst-case feedback with a
bias), and the dangerous starts are special (aimed at a centre, on a singular line of the field).
:func:`falsify` therefore searches parametrised families of inputs and starts with CMA-ES (the
``cma`` package) or the cross-entropy method, and minimises the least clearance along the step
arcs, ``min_t info["step_clearance"]`` (negative: the robot penetrated an obstacle).

A candidate is a point z in the unit cube. Its first coordinates choose the start:

* ``u`` picks one (scenario sample, obstacle) pair; scenarios with random obstacles are sampled
  through the env seed (``samples`` seeds from ``seed`` on), fixed scenarios have one sample;
* ``phi`` is the direction from the obstacle's centre to the start, and ``rho`` the fraction of
  the free segment of that ray, from just outside the hysteresis disc M_h to ``START_REACH``
  beyond it, clipped where the ray leaves the workspace or meets another M_h (a start in the safe
  set M_s, as Property 2 assumes; candidates without such a start are infeasible);
* start kind ``"aimed"``: the heading points at the centre plus an offset in
  [-HEADING_OFFSET, HEADING_OFFSET]; start kind ``"singular"``: exactly at the centre. With no
  input before entry the goal point of Sec. 3.3 is then extrapolated through the obstacle, and
  the robot rides the line through the goal point and the centre, beyond the centre: the
  singular line of the field, the stable manifold of its saddle.

The remaining coordinates are the input family's parameters (see :data:`FAMILIES`):

* ``piecewise``: K = SEGMENTS deflections in [-1, 1], each held SEGMENT_SECONDS from the start
  (the last one held after that);
* ``piecewise-after-entry``: zero until the robot first enters a danger set M_d
  (``info["zone"] == "danger"``), then the K segments;
* ``constant-after-entry``: zero until the first entry into M_d, then a constant c in [-1, 1];
* ``worst-case-bias``: while a field is active (``info["active_obstacle"] >= 0``)
  a = clip(sgn(theta_tilde) g + b, -1, 1) with g in [0, 1] and b in [-1, 1] (g = 1, b = 0 is
  the adversary of Property 2, Eq. 19); otherwise a saturated turn toward the nearest
  obstacle's centre, a = clip(AIM_GAIN bearing, -1, 1).

The families above lean on the harmonic filter: its zones mark the entry, and theta_tilde is its
field's heading error. The observation-only families (:data:`OBSERVATION_FAMILIES`) read nothing
but the observation, so they search any filter as hard as the harmonic one:

* ``bearing-feedback``: a = clip(g beta + b, -1, 1) throughout, beta the bearing of the nearest
  obstacle's centre in the robot frame, g in [-FEEDBACK_GAIN, FEEDBACK_GAIN], b in [-1, 1]
  (g > 0 steers at the obstacle, b offsets the aim toward a tangent);
* ``feedback-then-constant``: that feedback until the nearest obstacle's clearance first drops
  below s in [0, SWITCH_CLEARANCE], then a constant c in [-1, 1];
* ``feedback-then-bang-bang``: the same switch, then c and -c alternately, each held a half
  period T in HALF_PERIOD (a chattering input that flips the side a filter turns to).

Deflections are rounded to float32, the precision of the action space, so that a recorded
session replays exactly. Candidates are evaluated in batches on
:class:`~shared_env.vector.SharedControlVectorEnv` (one env per candidate, each reset with its
own seed and start). An episode ends at a collision or another termination, once the robot is
back in M_s after having entered M_d (the encounter is over), or after ``horizon`` seconds.

The same seed gives the same result: each candidate's episode depends only on its own seed,
start and inputs, and the optimisers draw from generators seeded from ``seed``.

Modules: :mod:`.space` (starts and the unit cube), :mod:`.families` (the input families),
:mod:`.evaluate` (episodes on the vector env, locally or as Ray tasks), :mod:`.optimise` (CMA-ES,
cross-entropy), :mod:`.result` (results, the worst case's files) and :mod:`.search`
(:func:`falsify`) and :mod:`.grid` (:func:`falsify_grid`: one row and one worst case per
filter, scenario and configuration).
"""

from shared_env.analysis.falsify.families import (
    FAMILIES,
    OBSERVATION_FAMILIES,
    SEGMENT_SECONDS,
    SEGMENTS,
    FamilyOperator,
    FamilyPolicy,
)
from shared_env.analysis.falsify.grid import falsify_grid
from shared_env.analysis.falsify.optimise import METHODS, CEMSearch, CMASearch
from shared_env.analysis.falsify.result import FalsificationResult, FamilyResult
from shared_env.analysis.falsify.search import ENGINES, HORIZON, falsify
from shared_env.analysis.falsify.space import START_KINDS, Candidate, SearchSpace

__all__ = [
    "ENGINES",
    "FAMILIES",
    "HORIZON",
    "METHODS",
    "OBSERVATION_FAMILIES",
    "SEGMENTS",
    "SEGMENT_SECONDS",
    "START_KINDS",
    "CEMSearch",
    "CMASearch",
    "Candidate",
    "FalsificationResult",
    "FamilyOperator",
    "FamilyPolicy",
    "FamilyResult",
    "SearchSpace",
    "falsify",
    "falsify_grid",
]
