"""Mutation score of the core (issue 13 item 6): a benchmark, not a test. Run: python benchmarks/mutation_score.py

mutmut 3 (PyPI) changes the core's code one small edit at a time (an operator, a constant, a default argument,
a dropped argument...) and runs the fast tests that cover the edited function on each such *mutant*: a mutant
that makes a test fail is *killed*, one that passes every covering test *survived* (a gap in the tests, or an
*equivalent* mutant: one that cannot change any observable behaviour). The target is a score of at least 90 %
per module, score = (killed + timeout) / (mutants - known equivalent).

What it does, never touching this working tree:
1. copies the repository into a temporary directory: ``git clone`` of this repository plus the working tree's
   modified and untracked files (not ignored ones), less its deleted ones; so uncommitted tests count;
2. finds mutmut 3 (the running interpreter, if it has it; else a tool venv, by default
   ``~/.cache/usvctl-mutmut/mutmut-<version>``, made once with ``python -m venv`` + ``pip install mutmut==<version>``
   and a ``.pth`` line that lends it this interpreter's site-packages for numpy, pymavlink and the rest);
3. appends a ``[tool.mutmut]`` table to the copy's pyproject.toml (the modules, the tests below) and runs
   ``mutmut run --max-children N`` there (mutmut copies the code to ``mutants/``, records which tests reach
   which function, then forks one child per mutant running only those tests, fastest first, stopping at the
   first failure);
4. reads mutmut's per-file results and prints, per module: mutants, killed, survived, no tests (no selected
   test calls the function), timeout/suspicious, known equivalent, score; then every survivor: module, line,
   function and the mutation (the line before and after), with the reason when it is a known equivalent
   (``EQUIVALENT`` below: matched by mutmut's name *and* the mutated text, so a renumbered mutant is not
   silently excused).

The tests: the fast unit tests of the core (TESTS). Left out: the three closed-loop simulation files (SLOW,
~95 s of the ~120 s the selection takes under mutmut's trampolines: a surviving mutant runs every covering
test, so they would make each survivor cost a minute and a full run a day; ``--include-slow`` puts them
back), likewise the closed-loop runs inside test_reattach.py and test_mirror_side.py (SLOW_TESTS), and the
few tests that edit or spy on a core function through its source or its ``__globals__`` (DESELECT), which
mutmut's trampoline replaces: under mutmut they fail on the unmutated code. mutmut runs with ``CI=1``, so
hypothesis loads its ``ci`` profile (no deadline, derandomized): under the trampolines on a loaded host its
200 ms deadline failed the stats run. Changing TESTS, SLOW_TESTS or DESELECT changes mutmut's test
selection, and mutmut then drops every result it keeps in a ``--workdir``: add tests to the files already
selected when re-testing survivors.

Time here (2 cores shared with other jobs, load ~4, ``--max-children 1``), measured on the 7 modules laws,
model, mixer, frames, controller, state_codec, ardupilot_motors (2751 mutants): mutant generation ~1 min, the
stats and clean-test runs ~1.5 min each, then mutmut runs the mutants whose covering tests are quickest first:
the first 766 took 5.5 min, a sample of every third of the remaining 1985 took 16 min (663 mutants, ~1.5 s
each), so a full run of those 7 modules takes about 1 hour and one of all 13 modules (4971 mutants) about 2
hours. A second run with ``--workdir`` on the same directory keeps mutmut's results and re-tests only what is
asked: ``--retest-survivors`` (after adding tests: tests/ is refreshed from this working tree and mutmut's
stats collected again) took 4 min for 272 survivors; ``--sample K`` finishes an interrupted run on a sample.
With safety in CORE (14 modules): controller, formation and safety have 3102 mutants; on a host loaded by other
work the first 1340 took 23 min, and the rest (the mutants of BoatController.step and _law, of the formation's
geometry and of the safety filter, each covered by a hundred tests or more) ran at about 10 s each: a full run
of those three is several hours there; a sample of the remainder (``--sample K``) gives the estimate.

Options: ``--modules laws mixer`` (a subset; default all 16), ``--max-children N`` (default 1), ``--workdir DIR``
(reuse or keep the copy; default a fresh temporary directory, removed at the end unless ``--keep``),
``--retest-survivors``, ``--include-slow``, ``--json FILE`` (the table and survivors as JSON),
``--report-only`` (print the tables of an existing ``--workdir`` without running).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MUTMUT_VERSION = "3.8.1"

CORE = ["laws", "model", "mixer", "frames", "formation", "state_codec", "ardupilot_motors", "ardupilot_rc",
        "controller", "neighbours", "bus_messages", "plant", "estimator", "safety", "override_timing", "lag_command"]

# The fast tests that exercise the core (no processes, no sockets). Missing files are skipped.
TESTS = [
    "tests/test_config_errors.py", "tests/test_failsafe_laws.py", "tests/test_formation.py", "tests/test_frames.py",
    "tests/test_guards.py",
    "tests/test_io_symbolic.py", "tests/test_mavlink_conversion.py", "tests/test_mixer.py",
    "tests/test_sim_faults.py", "tests/test_tick_clock.py", "tests/test_trajectory.py",
    "tests/links/test_links_codec.py", "tests/links/test_ardupilot_rc.py", "tests/links/test_autopilot_settings.py",
    "tests/sitl/test_sitl_motors_ugv.py",
    "tests/test_mutation_kills.py", "tests/test_safety.py", "tests/test_reattach.py", "tests/test_mirror_side.py",
    "tests/test_throttle_slew.py", "tests/test_override_timing.py", "tests/test_lag_command.py",
]
# Closed-loop simulations of whole scenarios, seconds each (see the module docstring).
SLOW = ["tests/test_closed_loop.py", "tests/test_scenarios.py", "tests/test_zero_dynamics.py"]
# The same in files of TESTS: their closed-loop runs (2-3 s each, seconds more under the trampolines, paid by
# every surviving controller or formation mutant), deselected unless --include-slow.
SLOW_TESTS = [
    "tests/test_reattach.py::test_followers_reattach_rejoin_and_converge",
    "tests/test_mirror_side.py::test_seed6_with_boat_6_started_mirrored",
]
# Tests that rebuild laws.hold_heading / ll / _lpsi_short_range from inspect.getsource or spy through
# laws._lpsi_short_range.__globals__: under mutmut the function is a trampoline (its source has mutmut's
# decorator, its globals are mutmut's), so they fail on the unmutated code and would stop the stats run.
DESELECT = [
    "tests/test_failsafe_laws.py::test_a_flipped_hold_heading_torque_ends_far_away",
    "tests/test_failsafe_laws.py::test_short_range_guard_tracks_the_turning_neighbours_desired_point",
    "tests/test_failsafe_laws.py::test_short_range_check_passes_on_its_fixed_case",
    "tests/test_failsafe_laws.py::test_short_range_check_catches_wrong_rotating_frame_terms",
    "tests/test_failsafe_laws.py::test_dls_check_catches_3000_times_weaker_damping",
]

# Known equivalent mutants: mutmut name -> (text the mutated line contains, why no behaviour can change).
# Checked against the mutant's diff on every run; a stale entry is reported, not applied.
_DISCARDED = "only the third component of the result is used (the others are discarded with _), and each component " \
             "of these frame maps depends on its own argument only"
EQUIVALENT: dict[str, tuple[str, str]] = {
    # frames: the one MAVLink-to-core conversion calls the 3-vector maps for one component
    "usvctl.core.frames.x_core_from_nav__mutmut_7": ("enu_from_ned(vn, ve, )", "the default of down is 0.0, the "
                                                    "value dropped"),
    "usvctl.core.frames.x_core_from_nav__mutmut_8": ("enu_from_ned(vn, ve, 1.0)", _DISCARDED),
    "usvctl.core.frames.x_core_from_nav__mutmut_10": ("flu_from_frd(None, 0.0, yawspeed)", _DISCARDED),
    "usvctl.core.frames.x_core_from_nav__mutmut_16": ("flu_from_frd(1.0, 0.0, yawspeed)", _DISCARDED),
    "usvctl.core.frames.x_core_from_nav__mutmut_17": ("flu_from_frd(0.0, 1.0, yawspeed)", _DISCARDED),
    "usvctl.core.frames.x_nav_from_core__mutmut_7": ("ned_from_enu(vx, vy, )", "the default of up is 0.0, the "
                                                    "value dropped"),
    "usvctl.core.frames.x_nav_from_core__mutmut_8": ("ned_from_enu(vx, vy, 1.0)", _DISCARDED),
    "usvctl.core.frames.x_nav_from_core__mutmut_10": ("frd_from_flu(None, 0.0, r)", _DISCARDED),
    "usvctl.core.frames.x_nav_from_core__mutmut_16": ("frd_from_flu(1.0, 0.0, r)", _DISCARDED),
    "usvctl.core.frames.x_nav_from_core__mutmut_17": ("frd_from_flu(0.0, 1.0, r)", _DISCARDED),
    # ardupilot_motors
    "usvctl.core.ardupilot_motors.x__lerp__mutmut_1": ("if t < t_lo:", "at t = t_lo the formula gives x + (y - x) * 0 "
                                                      "/ (t_hi - t_lo) = x exactly (the callers' bounds differ)"),
    "usvctl.core.ardupilot_motors.x__lerp__mutmut_2": ("if t > t_hi:", "at t = t_hi the formula gives x + (y - x) * 1; "
                                                      "the callers have y = 1 and x = 1 / saturation in (0, 1), and "
                                                      "x + fl(1 - x) = 1 exactly (1 - x is exact for x >= 1/2; below, its "
                                                      "rounding error <= 2^-54 rounds away in the sum)"),
    "usvctl.core.ardupilot_motors.x__cdiv__mutmut_7": ("(a > 0) == (b > 0)", "differs only at a = 0, where q = 0 = -q"),
    "usvctl.core.ardupilot_motors.x__cdiv__mutmut_8": ("(a >= 1) == (b > 0)", "a is an int: a >= 1 is a > 0; at a = 0, "
                                                      "q = 0 = -q"),
    "usvctl.core.ardupilot_motors.x__cdiv__mutmut_10": ("(b >= 0)", "differs only at b = 0, where abs(a) // 0 has "
                                                       "already raised ZeroDivisionError"),
    "usvctl.core.ardupilot_motors.x_pwm_to_control__mutmut_15": ("r_in >= trim_high", "at r_in = trim_high the scaled "
                                                                "value is high * 0 / (...) = 0, the dead zone's 0"),
    "usvctl.core.ardupilot_motors.x_pwm_to_control__mutmut_25": ("r_in <= trim_low", "at r_in = trim_low the scaled "
                                                                "value is 0, the dead zone's 0"),
    "usvctl.core.ardupilot_motors.x_esc_command__mutmut_4": ("if pwm > pwm_trim:", "at pwm = trim both branches give "
                                                            "0 / positive = 0.0"),
    "usvctl.core.ardupilot_motors.x_esc_command__mutmut_27": ("c <= -1.0", "at c = -1 both return -1.0"),
    "usvctl.core.ardupilot_motors.x_esc_command__mutmut_33": ("c >= 1.0", "at c = 1 both return 1.0"),
    "usvctl.core.ardupilot_motors.x_pwm_from_angle__mutmut_9": ("if scaled >= 0:", "at 0 both give trim + int(0.0) = "
                                                               "trim - int(-0.0) = trim"),
    "usvctl.core.ardupilot_motors.x_scaled_throttle__mutmut_5": ("if throttle_min >= 0:", "with throttle_min = 0 the "
                                                                "offset is +-0 and the scale 1: throttle unchanged"),
    "usvctl.core.ardupilot_motors.x_scaled_throttle__mutmut_17": ("throttle <= 0 else", "throttle = 0 has returned "
                                                                 "before"),
    "usvctl.core.ardupilot_motors.x_scaled_throttle__mutmut_34": ("throttle <= 0.0 else", "throttle = 0 has returned "
                                                                 "before, and the MOT_THR_MIN offset keeps its sign"),
    "usvctl.core.ardupilot_motors.x_scaled_throttle__mutmut_68": ("100.0 / sign", "sign is +-1: 100 / sign == 100 * "
                                                                 "sign exactly"),
    "usvctl.core.ardupilot_motors.x_skid_mix__mutmut_43": ("if t <= best", "at t = best both ranges are (1 - lower) / 2 "
                                                          "(to one rounding when 1 + lower is inexact, 1 < asym < 2)"),
    "usvctl.core.ardupilot_motors.x_skid_mix__mutmut_88": ("if mix > 0.5:", "at MOT_STR_THR_MIX = 0.5 ArduPilot's two "
                                                          "branches agree: s' = s / sat, t' = t / sat either way (to "
                                                          "rounding)"),
    "usvctl.core.ardupilot_motors.x_skid_mix__mutmut_145": ("if t > best", "at t = best, 1 - t = t - lower = (1 - lower)"
                                                           " / 2 (to one rounding)"),
    "usvctl.core.ardupilot_motors.x_skid_mix__mutmut_151": ("if right <= 0.0:", "0 * asym = 0"),
    # state_codec
    "usvctl.core.state_codec.x_fleet_tag__mutmut_11": ('encode("UTF-8")', "Python's codec names are case-insensitive"),
    "usvctl.core.state_codec.x_encode__mutmut_43": ("values[7:11]", "the list has 10 items: [7:11] is [7:10]"),
    # laws
    "usvctl.core.laws.x__lpsi_short_range__mutmut_12": ("_finite(beta, beta_dd)", "the check guards math.cos(beta); an "
                                                       "infinite beta' makes vel non-finite and track_point's own "
                                                       "_finite(F, T) returns the same neutral result (guard non_finite)"),
    "usvctl.core.laws.x__lpsi_short_range__mutmut_13": ("_finite(beta, beta_dot, )", "as mutant 12, for beta''"),
    # mixer
    "usvctl.core.mixer.xǁThrustCurveǁthrust__mutmut_7": ("cmd <= -1.0", "at cmd = -1 both give c = -1.0"),
    "usvctl.core.mixer.xǁThrustCurveǁthrust__mutmut_13": ("cmd >= 1.0", "at cmd = 1 both give c = 1.0"),
    "usvctl.core.mixer.x__keys__mutmut_7": ("'XXmixer specXX'", "unreachable: _keys is called with where = '' only "
                                            "by mixer_from_config, after its own check that spec is a mapping"),
    "usvctl.core.mixer.x__keys__mutmut_8": ("'MIXER SPEC'", "as mutant 7"),
    "usvctl.core.mixer.x__keys__mutmut_6": ("rstrip('XX.XX')", "the three callers pass where = '', 'thruster.' or "
                                            "'propeller.': stripping trailing 'X' and '.' leaves what stripping '.' "
                                            "does (no X before the dot)"),
    "usvctl.core.mixer.x__clip__mutmut_3": ("lo if x <= lo else", "at x = lo both return lo (the same float)"),
    "usvctl.core.mixer.x__clip__mutmut_6": ("hi if x >= hi else", "at x = hi both return hi"),
    "usvctl.core.mixer.xǁThrustCurveǁcommand__mutmut_9": ("self.max_forward if thrust > 0 else", "differs only at "
                                                         "thrust = +-0, where x = 0 / either maximum = 0.0 (NaN "
                                                         "has returned before)"),
    "usvctl.core.mixer.xǁThrustCurveǁthrust__mutmut_26": ("self.max_forward if c > 0 else", "differs only at c = "
                                                         "+-0, where shape * either maximum is the same zero"),
    "usvctl.core.mixer.xǁTwinThrustersǁhalfplanes__mutmut_1": ("u: float = 1.0", "u is not read (fixed thrusters)"),
    "usvctl.core.mixer.xǁTwinThrustersǁto_commands__mutmut_108": ("if (s >= 1.0) and False else", "s starts at 1 and "
                                                                  "only decreases: unscaled, s = 1.0 and 1.0 * F, "
                                                                  "1.0 * D are F, D exactly"),
    "usvctl.core.mixer.xǁTwinThrustersǁto_commands__mutmut_110": ("if s > 1.0 else", "as mutant 108 (s is never above 1)"),
    "usvctl.core.mixer.xǁTwinThrustersǁto_commands__mutmut_111": ("if s >= 2.0 else", "as mutant 108"),
    "usvctl.core.mixer.xǁTwinThrustersǁto_commands__mutmut_77": ("s = 2.0", "s only decides s >= 1 (the request "
                                                                 "as it is) or scales by the smaller ratio below 1: "
                                                                 "min(2, r) < 1 exactly when min(1, r) < 1, and "
                                                                 "then they are equal"),
    # model
    "usvctl.core.model.x_derivatives__mutmut_31": ("reshape(-2, 2)", "numpy (2.4 here) takes any negative size as the "
                                                   "one to infer: the same (N, 2) array"),
    "usvctl.core.model.x_derivatives__mutmut_88": ("reshape(-2, 2)", "as mutant 31, for the current"),
    # controller
    "usvctl.core.controller.xǁFailsafeǁall_well__mutmut_1": ("self.fallback is not None and self.theta_hold",
                                                             "differs only with mode NONE and one of fallback / "
                                                             "theta_hold set: unreachable (fall_back and hold set the "
                                                             "mode, only all_well clears them, all together)"),
    "usvctl.core.controller.xǁFailsafeǁall_well__mutmut_4": ("self.fallback is None", "in the reachable states it only "
                                                             "rewrites NONE, '', None, None over the same values"),
    "usvctl.core.controller.xǁFailsafeǁall_well__mutmut_5": ("self.theta_hold is None", "true only where the first "
                                                             "two terms are false, i.e. mode NONE and nothing held: it "
                                                             "rewrites the same values"),
    "usvctl.core.controller.xǁFailsafeǁfall_back__mutmut_39": ("'XX, XX'.join", "fall_back is entered with exactly one "
                                                               "unusable neighbour (an l-l boat left with one of two): "
                                                               "a one-item join has no separator"),
    "usvctl.core.controller.xǁFailsafeǁusable__mutmut_8": ('"XXlostXX"', "the default status is only compared with "
                                                           "FRESH: any other text acts as lost"),
    "usvctl.core.controller.xǁFailsafeǁusable__mutmut_9": ('"LOST"', "as mutant 8"),
    # laws, l-psi
    "usvctl.core.laws.x_lpsi__mutmut_86": ("_finite(F, )", "F and T combine the same w1, w2 with cos and sin of one "
                                           "angle: a non-finite w makes both non-finite (inf, or inf * 0 = NaN)"),
    # ardupilot_rc
    "usvctl.core.ardupilot_rc.x_skid_controls__mutmut_11": ("left if left > 0 else", "differs only at left = +-0.0 "
                                                            "(NaN takes the else branch in both), where left / a, a "
                                                            ">= 1, is the same signed zero"),
    "usvctl.core.ardupilot_rc.x_skid_controls__mutmut_17": ("right if right > 0 else", "as mutant 11, for right"),
    "usvctl.core.ardupilot_rc.x_unscaled_throttle__mutmut_11": ("output <= 0.0", "output = +-0 has returned before"
                                                              " (and NaN fails both tests)"),
    "usvctl.core.ardupilot_rc.xǁAutopilotSettingsǁcurve_step__mutmut_12": ("if e >= 0:", "e = 0 has returned before "
                                                                            "(_expo_on(0) is False)"),
    "usvctl.core.ardupilot_rc.xǁOutputShaperǁoverride__mutmut_52": ("min(_u(None, 1.0)", "_u(curve, 1.0) is "
                                                                   "thrust(1) / max_forward = 1.0 * max_forward / "
                                                                   "max_forward = 1.0 exactly for every curve (the "
                                                                   "shape of 1 is 1, linear or quadratic), and 1.0 "
                                                                   "without one: the same top"),
    # (override's ``held != 2.0``, listed here before deaf96d as mutant 13, now 9, is not equivalent: it agrees at
    # held = 1 only; tests/test_mutation_kills.py's timed-residual clamp test kills it at held = 2)
    # formation
    "usvctl.core.formation.x_smoothstep5__mutmut_1": ("tau < 0.0", "the quintic is (0, 0, 0) at tau = 0 exactly"),
    "usvctl.core.formation.x_smoothstep5__mutmut_6": ("tau > 1.0", "the quintic is (1, 0, 0) at tau = 1 exactly"),
    "usvctl.core.formation.xǁFormationǁtransition_path_length__mutmut_2": ("longest = None", "overwritten by the "
                                                                           "max below before any use"),
    "usvctl.core.formation.xǁFormationǁtransition_path_length__mutmut_3": ("longest = 1.0", "as mutant 2"),
    "usvctl.core.formation.xǁFormationǁtransition_path_length__mutmut_21": ("k / samples, 1.0, 0.0)", "only the "
                                                                            "places are used: s' and s'' scale rates"),
    "usvctl.core.formation.xǁFormationǁtransition_path_length__mutmut_22": ("k / samples, 0.0, 1.0)", "as mutant 21"),
    "usvctl.core.formation.xǁFormationǁtransition_path_length__mutmut_41": ("default=None", "max's default is used "
                                                                            "only with no follower, and a formation "
                                                                            "without followers has no shape to change"),
    "usvctl.core.formation.xǁFormationǁtransition_path_length__mutmut_43": ("max(lengths.values(), )", "as mutant 41"),
    "usvctl.core.formation.xǁFormationǁtransition_path_length__mutmut_44": ("default=1.0", "as mutant 41"),
    "usvctl.core.formation.xǁFormationǁdesired__mutmut_11": ("cur.over < 0.0", "with over 0 the next test, t >= at + "
                                                             "over, is true whenever the change is active (t >= at)"),
    "usvctl.core.formation.xǁFormationǁ_moving_places__mutmut_128": ('pair = ""', "the pair is read only for l-psi "
                                                                     "boats (_blend_slots); this is the l-l branch"),
    "usvctl.core.formation.x_desired_centre__mutmut_47": ("ll_point(a[:3]", "ll_point reads only [0] and [1] of its "
                                                          "centres"),
    "usvctl.core.formation.x_desired_centre__mutmut_48": ("b[:3], want2.value", "as mutant 47"),
    "usvctl.core.formation.x_side_of__mutmut_21": ('"left" if cross >= 0', "differs only for p on the line (cross "
                                                   "0); the one caller, values_from_place, refuses |sin| < "
                                                   "SIN_MIN_GEOMETRY first"),
    "usvctl.core.formation.xǁFormationǁdesired_between__mutmut_10": ("cur.over < 0.0", "as desired's mutant 11: with "
                                                                   "over 0 the next test, t >= at + over, is true "
                                                                   "whenever the change is active"),
    "usvctl.core.formation.xǁFormationǁdesired_between__mutmut_25": ("cur.shape, cur.shape, 1.0, 0.0, 0.0)", "from a "
                                                                   "shape to itself every difference that s, s' and "
                                                                   "s'' multiply (d0, dl, wrap_pi(0)) is exactly 0.0"),
    "usvctl.core.formation.xǁFormationǁdesired_between__mutmut_26": ("cur.shape, cur.shape, 0.0, 1.0, 0.0)",
                                                                   "as mutant 25"),
    "usvctl.core.formation.xǁFormationǁdesired_between__mutmut_27": ("cur.shape, cur.shape, 0.0, 0.0, 1.0)",
                                                                   "as mutant 25"),
    # controller, re-attachment and the mirror side
    "usvctl.core.controller.xǁBoatControllerǁ_attached__mutmut_53": ("(j in usable) and False", "Failsafe.usable "
                                                                     "takes each state from views (out[j] = s of "
                                                                     "views.get(j)): usable[j] is views[j][0]"),
    "usvctl.core.controller.xǁBoatControllerǁ_attached__mutmut_82": ("fresh_start = None", "fresh_start is true only "
                                                                     "on the first call, made with every own neighbour "
                                                                     "usable: the pick is then the boat's own law "
                                                                     "(flying == pick unless holding, a branch of its "
                                                                     "own) or the mirror side (the branch before)"),
    "usvctl.core.controller.xǁBoatControllerǁ_attached__mutmut_95": ("nbs, None, states, want)   # also at a start",
                                                                     "the mirror side's pick is ('lpsi', (n1,), None): "
                                                                     "side is None already"),
    "usvctl.core.controller.xǁBoatControllerǁ__init____mutmut_22": ("None if (self.virtual) and False else safety",
                                                                     "a virtual vehicle's step returns before the "
                                                                     "safety layer is read"),
    "usvctl.core.controller.xǁBoatControllerǁstep__mutmut_81": ("(math.isfinite(res.F) or math.isfinite(res.T))",
                                                                 "every law returns guard non_finite (its _neutral) "
                                                                 "whenever F or T is not finite, and the stopped "
                                                                 "result is 0, 0: the first test decides"),
    "usvctl.core.controller.xǁBoatControllerǁ_attached__mutmut_108": ("None if (original) and False else "
                                                                      "Attachment", "an at-once attachment to the "
                                                                      "boat's own neighbours is dropped by the next "
                                                                      "test (original and t >= since + 0) before "
                                                                      "anything reads it"),
    "usvctl.core.controller.xǁBoatControllerǁ_attached__mutmut_114": ("Attachment(law, nbs, side, t, None, 0.0)",
                                                                      "an attachment of over 0 returns its target "
                                                                      "before reading start (Attachment.blend), and "
                                                                      "nothing else reads it"),
    "usvctl.core.controller.xǁBoatControllerǁ_attached__mutmut_122": ("Attachment(law, nbs, side, t, (1.0, 0.0), 0.0)",
                                                                      "as mutant 114"),
    "usvctl.core.controller.xǁBoatControllerǁ_attached__mutmut_123": ("Attachment(law, nbs, side, t, (0.0, 1.0), 0.0)",
                                                                      "as mutant 114"),
    "usvctl.core.controller.xǁBoatControllerǁ_attachment_for__mutmut_24": ("self._mirrored = None", "_mirrored is only "
                                                                           "tested for truth: None acts as False"),
    "usvctl.core.controller.xǁBoatControllerǁ_on_mirror_side__mutmut_11": ("slot = None", "a cache miss: the slot's "
                                                                           "distance is computed again from the same "
                                                                           "fixed slots (Formation.slots), the same "
                                                                           "float"),
    "usvctl.core.controller.xǁBoatControllerǁ_on_mirror_side__mutmut_12": ("self._slot_side.get(None)",
                                                                           "as mutant 11"),
    "usvctl.core.controller.xǁBoatControllerǁ_on_mirror_side__mutmut_44": (") / (1.0 if b.side", "x / 1 = x * 1 and "
                                                                           "x / -1 = x * -1 exactly"),
    "usvctl.core.controller.xǁBoatControllerǁ_replacements__mutmut_6": ('getattr(self.boat, "reattach", None) or ()',
                                                                        "None or () is ()"),
    # safety
    "usvctl.core.safety.xǁSafetyFilterǁapply__mutmut_1": ("if not others and not", "filter makes the same checks and "
                                                          "returns the same SafetyResult(F, T): with nobody around "
                                                          "the screen's loop ends in its else (F, T), and a "
                                                          "non-finite output reaches filter (NaN fails the reach "
                                                          "test) or that else"),
    "usvctl.core.safety.xǁSafetyFilterǁapply__mutmut_4": ("(math.isfinite(F) or math.isfinite(T))", "as mutant 1"),
    "usvctl.core.safety.xǁSafetyFilterǁapply__mutmut_55": ("j in stands_on and age < stale:", "a more conservative screen: the tick goes to filter, which is exactly the answer, and where the screen passed no barrier binds (its bound), so filter returns the law's output too (a "
                                                           "member that gives way, at the stale age exactly, is "
                                                           "screened instead of skipped)"),
    "usvctl.core.safety.xǁSafetyFilterǁapply__mutmut_56": ("break", "as mutant 55: a member without a state or one "
                                                           "that gives way sends the tick to filter"),
    "usvctl.core.safety.xǁSafetyFilterǁapply__mutmut_59": ("if not 0.0 < age <= stale:", "as mutant 55, at age 0"),
    "usvctl.core.safety.xǁSafetyFilterǁapply__mutmut_60": ("if not 0.0 <= age < stale:", "as mutant 55, at the stale "
                                                           "age"),
    "usvctl.core.safety.xǁSafetyFilterǁapply__mutmut_92": ("1.5 * abs(lax * age * age)", "as mutant 55: a larger "
                                                           "reach"),
    "usvctl.core.safety.xǁSafetyFilterǁapply__mutmut_97": ("1.5 * abs(lay * age * age)", "as mutant 92"),
    "usvctl.core.safety.xǁSafetyFilterǁfilter__mutmut_1": ("if not obstacles and not", "with no obstacle the broken "
                                                           "list is empty (SafetyResult(F, T)); a non-finite output "
                                                           "makes every n . z NaN, never below beta: the same "
                                                           "SafetyResult(F, T)"),
    "usvctl.core.safety.x__vertices__mutmut_17": ("(abs(bx) + abs(by)) - 1e-300", "differs only where 1e-12 |a| |b| "
                                                  "< 1e-300, rows of norm below 1e-144: the rows are unit barrier "
                                                  "normals and the mixer's (1, +-2 / b), (0, 1)"),
    "usvctl.core.safety.x__least_slack__mutmut_41": ("(z is not None) or True", "z is never None: hi starts where "
                                                     "corner 0 (a vertex of the box, kept by _vertices only if it "
                                                     "satisfies the box) satisfies every relaxed barrier, so the "
                                                     "combined rows have it as a vertex, and the bisection moves hi "
                                                     "only to slacks it found feasible"),
    "usvctl.core.safety.x__least_slack__mutmut_43": ("else corners[1]", "as mutant 41: the fallback is unreachable"),
    "usvctl.core.ardupilot_rc.xǁAutopilotSettingsǁrounding_bound__mutmut_18": ("if self.throttle_min >= 0 else",
                                                                           "at MOT_THR_MIN 0 the jump 2 f(0) is 0 "
                                                                           "for every expo: f(0) = ((e - 1) + "
                                                                           "sqrt((1 - e)^2)) / 2e and sqrt(x^2) = "
                                                                           "|x| exactly in IEEE arithmetic"),
    "usvctl.core.ardupilot_rc.xǁAutopilotSettingsǁrounding_bound__mutmut_9": ("(self.throttle_min > 0) or True",
                                                                          "as mutant 18: the jump of MOT_THR_MIN 0 "
                                                                          "is 0 (MOT_THR_MIN is clamped to >= 0)"),
    "usvctl.core.ardupilot_rc.xǁThrottleSlewǁreset__mutmut_3": ("0.0, 1.0, math.nan", "wanted is written before "
                                                               "it is read: after a reset t is NaN, so the next "
                                                               "mean_over carries nothing and sets wanted"),
    "usvctl.core.ardupilot_rc.xǁOutputShaperǁoverride__mutmut_66": ("max(_u(curve, -2.0)", "ThrustCurve.thrust "
                                                                    "clips its command to [-1, 1]: u(-2) = u(-1) "
                                                                    "for a thruster; a rudder (no curve) at full "
                                                                    "deflection reaches its servo's end exactly, "
                                                                    "so its residual there stays 0"),
    # lag_command: the first command's state and the gap's boundary
    "usvctl.core.lag_command.xǁLagCommandǁ__init____mutmut_23": ('None = ""', "_sent is written before it is read: "
                                                                "the first command restarts (its gap from NaN is "
                                                                "NaN) and sets it"),
    "usvctl.core.lag_command.xǁLagCommandǁcommand__mutmut_13": ("0.0 <= gap < self.max_gap", "differs only for a "
                                                                "gap of exactly MAX_GAP_TICKS periods"),
    # override_timing: the report's boundary and the search's range
    "usvctl.core.override_timing.xǁOverrideTimingǁreported__mutmut_3": ("e[0] <= t - SAME_S", "differs only for "
                                                                        "a stamp exactly SAME_S before the report's, "
                                                                        "the edge of a tolerance for one instant"),
    "usvctl.core.override_timing.xǁOverrideTimingǁreported__mutmut_23": ("range(len(assumed) - 2, -2, -1)",
                                                                         "the extra index -1 is the newest, whose "
                                                                         "pulses were just found to differ"),
}

KILLED, SURVIVED, NO_TESTS, TIMEOUT, SUSPICIOUS, NOT_CHECKED = (
    "killed", "survived", "no tests", "timeout", "suspicious", "not checked")


def status_of(code: int | None) -> str:
    """mutmut 3's exit-code classes (mutmut.stats.status_by_exit_code)."""
    if code is None:
        return NOT_CHECKED
    if code in (1, 3, 37):                  # 37: caught by the type checker (not configured here)
        return KILLED
    if code == 0:
        return SURVIVED
    if code in (5, 33):
        return NO_TESTS
    if code in (36, 24, -24, 152, 255):
        return TIMEOUT
    return SUSPICIOUS


# ==== the copy ==============================================================================================

def git_lines(*args: str) -> list[str]:
    out = subprocess.run(["git", "-C", str(ROOT), *args], check=True, capture_output=True).stdout
    return [p for p in out.decode().split("\0") if p]


def make_copy(dest: Path) -> None:
    """A clone of ROOT's HEAD with ROOT's working tree on top (modified and untracked, non-ignored files)."""
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(dest)], check=True)
    for rel in git_lines("ls-files", "-z", "--modified", "--others", "--exclude-standard"):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    for rel in git_lines("ls-files", "-z", "--deleted"):
        (dest / rel).unlink(missing_ok=True)


def sync_tests(repo: Path) -> None:
    """Copy this working tree's tests/ over the copy's (new tests count in a re-run; the code under test, whose
    mutants mutmut already made, stays the copy's)."""
    for src in (ROOT / "tests").rglob("*.py"):
        dst = repo / src.relative_to(ROOT)
        if not dst.exists() or dst.read_bytes() != src.read_bytes():
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)


def mutmut_table(modules: list[str], tests: list[str], deselect: list[str]) -> str:
    q = json.dumps
    return ("\n\n# Appended by benchmarks/mutation_score.py (a temporary copy only).\n[tool.mutmut]\n"
            f"source_paths = {q(['usvctl/'])}\n"
            f"only_mutate = {q([f'usvctl/core/{m}.py' for m in modules])}\n"
            f"also_copy = {q(['sitl/', 'config/'])}\n"
            f"pytest_add_cli_args = {q(['-p', 'no:cacheprovider', '-W', 'ignore::RuntimeWarning'])}\n"
            f"pytest_add_cli_args_test_selection = {q(tests + [a for t in deselect for a in ('--deselect', t)])}\n")


def configure(repo: Path, modules: list[str], include_slow: bool) -> None:
    pyproject = repo / "pyproject.toml"
    text = pyproject.read_text()
    marker = "\n\n# Appended by benchmarks/mutation_score.py"
    if marker in text:
        text = text[:text.index(marker)]
    elif "[tool.mutmut]" in text:
        sys.exit("the repository's pyproject.toml already has a [tool.mutmut] table: merge it into this script")
    tests = [t for t in TESTS + (SLOW if include_slow else []) if (repo / t).exists()]
    new = text + mutmut_table(modules, tests, DESELECT + ([] if include_slow else SLOW_TESTS))
    if new != pyproject.read_text():
        pyproject.write_text(new)
        # mutmut's stats map each function to its tests; they are only valid for the configuration they were
        # collected with (other modules mutated, other tests): start them again
        (repo / "mutants" / "mutmut-stats.json").unlink(missing_ok=True)


# ==== the tool ==============================================================================================

def has_mutmut(python: str) -> bool:
    if not Path(python).exists():             # the tool venv not made yet
        return False
    code = f"import mutmut, sys; sys.exit(0 if mutmut.__version__.split('.')[0] == '{MUTMUT_VERSION[0]}' else 1)"
    return subprocess.run([python, "-c", code], capture_output=True).returncode == 0


def tool_python(venv: Path) -> str:
    """An interpreter with mutmut 3 that also imports this project's dependencies."""
    if has_mutmut(sys.executable):
        return sys.executable
    python = venv / "bin" / "python"
    if not has_mutmut(str(python)):
        print(f"installing mutmut {MUTMUT_VERSION} into {venv}", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "--quiet", f"mutmut=={MUTMUT_VERSION}"], check=True)
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    # appended after the tool venv's own packages: mutmut's dependencies win, the project's come from here.
    # Not a site dir, so this venv's .pth files (the editable install of usvctl) are not run: the copy's
    # code is the one imported. Written on every run: the venv that lent them first may be gone since
    lend = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    Path(site, "zz_usvctl_project_deps.pth").write_text("\n".join(sorted(lend)) + "\n")
    return str(python)


MUTMUT_MAIN = "import sys; from mutmut.__main__ import cli; sys.argv[0] = 'mutmut'; cli()"

DIFFS = """
import json, sys
from mutmut.mutation.diff_apply import get_diff_for_mutant
out = {}
for name, path in json.load(sys.stdin):
    try:
        out[name] = get_diff_for_mutant(name, path=path)
    except Exception as e:
        out[name] = f"(no diff: {e!r})"
json.dump(out, sys.stdout)
"""


# ==== the report ============================================================================================

def function_of(name: str) -> str:
    """'usvctl.core.controller.xǁControllerǁstep__mutmut_3' -> 'Controller.step'; 'x_wrap_pi__mutmut_7' -> 'wrap_pi'."""
    tail = name.rsplit(".", 1)[-1].rsplit("__mutmut_", 1)[0]
    if tail.startswith("xǁ"):
        return ".".join(p for p in tail[2:].split("ǁ") if p)
    return tail[2:] if tail.startswith("x_") else tail


def def_spans(source: str) -> dict[str, tuple[int, int]]:
    spans: dict[str, tuple[int, int]] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                spans[prefix + child.name] = (child.lineno, child.end_lineno or child.lineno)
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")

    visit(ast.parse(source), "")
    return spans


def changed_lines(diff: str) -> tuple[list[str], list[str]]:
    body = [ln for ln in diff.splitlines() if not ln.startswith(("---", "+++", "@@"))]
    return [ln[1:] for ln in body if ln.startswith("-")], [ln[1:] for ln in body if ln.startswith("+")]


def line_of(source_lines: list[str], span: tuple[int, int] | None, old: list[str]) -> int | None:
    if span is None:
        return None
    if not old:
        return span[0]
    want = old[0].strip()
    for i in range(span[0] - 1, min(span[1], len(source_lines))):
        if source_lines[i].strip() == want:
            return i + 1
    return span[0]


def sample_unchecked(repo: Path, modules: list[str], k: int) -> list[str]:
    """Every k-th not yet checked mutant of each function (mutmut's numbering order), for a partial run."""
    picked = []
    for m in modules:
        meta = repo / "mutants" / "usvctl" / "core" / f"{m}.py.meta"
        if not meta.exists():
            continue
        by_function: dict[str, list[tuple[int, str]]] = {}
        for name, code in json.loads(meta.read_text())["exit_code_by_key"].items():
            if code is None:
                base, _, num = name.rpartition("__mutmut_")
                by_function.setdefault(base, []).append((int(num), name))
        for items in by_function.values():
            picked += [name for _, name in sorted(items)[::k]]
    return picked


def collect(repo: Path, python: str, modules: list[str], diffs: bool = True) -> dict:
    rows, survivors, pending = [], [], []
    for m in modules:
        meta = repo / "mutants" / "usvctl" / "core" / f"{m}.py.meta"
        codes = json.loads(meta.read_text())["exit_code_by_key"] if meta.exists() else {}
        counts = {s: 0 for s in (KILLED, SURVIVED, NO_TESTS, TIMEOUT, SUSPICIOUS, NOT_CHECKED)}
        for name, code in sorted(codes.items()):
            st = status_of(code)
            counts[st] += 1
            if st in (SURVIVED, NO_TESTS, NOT_CHECKED):
                if st != NOT_CHECKED:
                    pending.append((name, f"usvctl/core/{m}.py"))
                survivors.append({"module": m, "name": name, "status": st})
        rows.append({"module": m, "mutants": len(codes), **counts})
    if not diffs:
        return {"rows": rows, "survivors": survivors}
    diff_of = {}
    if pending:
        res = subprocess.run([python, "-c", DIFFS], cwd=repo, input=json.dumps(pending), capture_output=True,
                             text=True)
        diff_of = json.loads(res.stdout) if res.returncode == 0 else {}
    sources: dict[str, tuple[list[str], dict]] = {}
    for s in survivors:
        if s["module"] not in sources:
            text = (repo / "usvctl" / "core" / f"{s['module']}.py").read_text()
            sources[s["module"]] = (text.splitlines(), def_spans(text))
        lines, spans = sources[s["module"]]
        old, new = changed_lines(diff_of.get(s["name"], ""))
        s["function"] = function_of(s["name"])
        s["line"] = line_of(lines, spans.get(s["function"]), old)
        s["before"], s["after"] = "\n".join(x.strip() for x in old), "\n".join(x.strip() for x in new)
        eq = EQUIVALENT.get(s["name"])
        s["equivalent"] = None
        if eq is not None:
            s["equivalent"] = eq[1] if eq[0] in s["after"] else f"STALE entry (expected {eq[0]!r}): recheck"
    for r in rows:
        r["equivalent"] = sum(1 for s in survivors if s["module"] == r["module"] and s["equivalent"]
                              and not s["equivalent"].startswith("STALE"))
        checked = r["mutants"] - r[NOT_CHECKED]
        denom = checked - r["equivalent"]
        r["score"] = (r[KILLED] + r[TIMEOUT]) / denom if denom else float("nan")
        r["raw_score"] = (r[KILLED] + r[TIMEOUT]) / checked if checked else float("nan")
    return {"rows": rows, "survivors": survivors}


def print_report(result: dict) -> None:
    rows = result["rows"]
    head = f"{'module':18} {'mutants':>7} {'killed':>7} {'survived':>8} {'no tests':>8} {'timeout/susp':>12} " \
           f"{'equiv':>5} {'score':>7} {'raw':>7}"
    print(head)
    print("-" * len(head))
    tot = {k: 0 for k in ("mutants", KILLED, SURVIVED, NO_TESTS, TIMEOUT, SUSPICIOUS, NOT_CHECKED, "equivalent")}
    for r in rows:
        for k in tot:
            tot[k] += r[k]
        flag = "" if r["score"] >= 0.9 else "  < 90 %"
        print(f"{r['module']:18} {r['mutants']:7d} {r[KILLED]:7d} {r[SURVIVED]:8d} {r[NO_TESTS]:8d} "
              f"{r[TIMEOUT] + r[SUSPICIOUS]:12d} {r['equivalent']:5d} {100 * r['score']:6.1f}% "
              f"{100 * r['raw_score']:6.1f}%{flag}" + (f"  ({r[NOT_CHECKED]} not checked)" if r[NOT_CHECKED] else ""))
    checked = tot["mutants"] - tot[NOT_CHECKED]
    denom = checked - tot["equivalent"]
    print("-" * len(head))
    print(f"{'total':18} {tot['mutants']:7d} {tot[KILLED]:7d} {tot[SURVIVED]:8d} {tot[NO_TESTS]:8d} "
          f"{tot[TIMEOUT] + tot[SUSPICIOUS]:12d} {tot['equivalent']:5d} "
          f"{100 * (tot[KILLED] + tot[TIMEOUT]) / max(denom, 1):6.1f}% "
          f"{100 * (tot[KILLED] + tot[TIMEOUT]) / max(checked, 1):6.1f}%"
          + (f"  ({tot[NOT_CHECKED]} not checked)" if tot[NOT_CHECKED] else ""))
    print("\nscore = (killed + timeout) / (checked mutants - known equivalent); raw = the same over all checked"
          "\n(not checked: an interrupted or --sample run)\n")
    surv = [s for s in result["survivors"] if s["status"] != NOT_CHECKED]
    print(f"surviving mutants ({len(surv)}; 'equivalent' ones with the reason):")
    for s in sorted(surv, key=lambda s: (s["module"], s["line"] or 0, s["name"])):
        tag = f"[{s['status']}]" + (" [equivalent]" if s["equivalent"] and not s["equivalent"].startswith("STALE")
                                    else "")
        print(f"  {s['module']}.py:{s['line']} {s['function']} {tag} {s['name'].rsplit('.', 1)[-1]}")
        for ln in s["before"].splitlines():
            print(f"      - {ln}")
        for ln in s["after"].splitlines():
            print(f"      + {ln}")
        if s["equivalent"]:
            print(f"      why: {s['equivalent']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--modules", nargs="+", default=CORE, help=f"subset of {' '.join(CORE)} (names or a,b,c)")
    ap.add_argument("--max-children", type=int, default=1, help="mutmut worker processes (default 1)")
    ap.add_argument("--workdir", type=Path, help="the copy's parent directory (reused if it holds one)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary copy")
    ap.add_argument("--retest-survivors", action="store_true", help="re-run survivors of an earlier run")
    ap.add_argument("--sample", type=int, metavar="K", help="with --workdir of an earlier (interrupted) run: "
                    "test only every K-th not yet checked mutant of each function (a quicker estimate)")
    ap.add_argument("--include-slow", action="store_true", help="also select " + " ".join(SLOW))
    ap.add_argument("--tool-venv", type=Path, default=Path.home() / ".cache" / "usvctl-mutmut" /
                    f"mutmut-{MUTMUT_VERSION}")
    ap.add_argument("--json", type=Path, help="write the table and survivors here")
    ap.add_argument("--report-only", action="store_true", help="print the tables of --workdir, run nothing")
    args = ap.parse_args()
    modules = [m.removesuffix(".py") for a in args.modules for m in a.split(",") if m]
    unknown = sorted(set(modules) - set(CORE))
    if unknown:
        ap.error(f"not core modules in scope: {unknown}")

    base = args.workdir or Path(tempfile.mkdtemp(prefix="usvctl-mutation-"))
    repo = base / "repo"
    python = tool_python(args.tool_venv)
    t0 = time.monotonic()
    try:
        if not args.report_only:
            if not (repo / ".git").exists():
                base.mkdir(parents=True, exist_ok=True)
                make_copy(repo)
                print(f"copy of {ROOT} in {repo}", flush=True)
            else:
                print(f"reusing {repo} (mutmut keeps its earlier results; tests/ refreshed from {ROOT})", flush=True)
                sync_tests(repo)
            configure(repo, modules, args.include_slow)
            names: list[str] = []
            if args.retest_survivors:
                names = [s["name"] for s in collect(repo, python, modules, diffs=False)["survivors"]
                         if s["status"] != NOT_CHECKED]
                if not names:
                    print("no survivors to re-test")
            if args.sample:
                names += sample_unchecked(repo, modules, args.sample)
            if not (args.retest_survivors or args.sample) or names:
                log = base / "mutmut.log"
                print(f"mutmut run --max-children {args.max_children} ({len(names) or 'all'} mutants), log: {log}",
                      flush=True)
                # hypothesis's "ci" profile (deadline off, derandomized): under the trampolines on a loaded host
                # a 200 ms deadline failed the stats run (test_ardupilot_rc's shaping test took 486 ms once);
                # an environment variable, not a pytest option, so the mutmut results it keeps stay valid
                env = {**os.environ, "CI": os.environ.get("CI", "1")}
                with open(log, "w") as f:
                    rc = subprocess.run([python, "-c", MUTMUT_MAIN, "run", "--max-children", str(args.max_children),
                                         *names], cwd=repo, stdout=f, stderr=subprocess.STDOUT, env=env).returncode
                if rc != 0:
                    print(f"mutmut exited {rc}; the end of {log}:")
                    print(log.read_text(errors="replace")[-3000:])
                    sys.exit(1)
        result = collect(repo, python, modules)
        result["seconds"] = time.monotonic() - t0
        print_report(result)
        print(f"\nwall time of this run: {result['seconds'] / 60:.1f} min")
        if args.json:
            args.json.write_text(json.dumps(result, indent=1))
    finally:
        if args.workdir is None and not args.keep:
            shutil.rmtree(base, ignore_errors=True)
        elif not args.report_only:
            print(f"copy kept in {repo}")


if __name__ == "__main__":
    main()
