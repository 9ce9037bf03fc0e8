"""Stimuli for perception studies: rank the trials worth showing, check them, export a whole stimulus set at once.

:func:`rank_trials` alters every trial of the study that does not encode (in the bundle's contrast) by each method
and gives one :class:`Row` per trial and method: ε̂ before and after, c, dist(v_h, v_a), the final distance, the
movement's duration and peak speed, the plausibility verdict of :mod:`kinencode.model.plausibility` against the study's
own human ranges, and the matched pair: the participant's own encoding trial nearest to the altered movement (by
dist on the velocities), so an experiment can show a real fearful reach beside an altered one. The alterations and
figures are computed once per (bundle, study, methods, e_des, online settings) and cached; sorting and filtering
are then free, which is what the app's panel needs.

:func:`export_stimuli` writes, for each chosen trial, the original movement (method ``original``, the control) and
each altered version into one folder, built in a temporary folder and renamed into place when complete::

    csv/<stimulus>.csv           tidy CSV at the data's own rate: x, y, z [m], vx, vy, vz [m/s], c(t), ε̂(t)
    c3d/<stimulus>.c3d           the wrist as one C3D point [mm], c(t) and ε̂(t) as analog channels
    joints/<stimulus>_<robot>.csv  the IK joint trajectory [rad] at the data's rate
    video/<stimulus>.mp4         the rendered stimulus (H.264, yuv420p, constant fps, no audio)
    arm/<stimulus>.csv, .c3d     with the point-light arm: shoulder, elbow, wrist, hand [m; C3D in mm]
    gltf/<stimulus>.glb          with gltf: the robot's or avatar's meshes animated, the wrist paths (glTF 2.0)
    bvh/<stimulus>.bvh           with bvh (the avatar only): its joint trajectory as BVH
    experiment/index.html        the browser experiment on jsPsych (lib/: its files, copied from node_modules)
    conditions.csv               one row per stimulus (practice first), with how each observer's order is formed
    manifest.json                every setting, seed, the bundle's fingerprint, figures, checks, SHA-256 of each file

``<stimulus>`` is ``<trial>_<method>``. Paths in ``conditions.csv`` are relative to the folder, with ``/``.

Continua (``levels=K``, :mod:`kinencode.stimuli.continuum`): each trial in K graded versions, ``<trial>_original``
(level 0) then ``<trial>_<method>_L<k>``, from the person's movement to the method's (and past it with ``beyond``);
each level's weight, ε̂, checks and ends-on-object in the manifest (failing levels marked, not dropped), and
:mod:`kinencode.stimuli.psychometric` reads the answers (PSE, slope, lapse per observer), and
:mod:`kinencode.stimuli.crossed` the model over observers and trials (each trial's shift of the PSE).

The automatic choice (no trials named) is :data:`SELECTION_RULE`: only clear stimuli are shown (:class:`Clarity`:
a control's ε̂ < 0.1, an altered one's ε̂ > 0.9, plausible and still ending on the object, final distance ≤ δ_pos;
fewer than n such trials is an error naming the thresholds that excluded the rest), held-out trials before trained
ones, then the closest to the person's own movement, at most ⌈n / participants⌉ per participant; the manifest's
``selection`` records the rule, how the methods were chosen and each chosen trial's figures (c, dist, final
distance, held out).

Orders (:mod:`kinencode.stimuli.orders`): each observer gets an order of their own, from the observer id and
``seed``: a Latin square over k = 1 + len(methods) versions (original first, then the methods in the order given),
its row rotated by the observer's number, shuffled within each block by a seed derived from the id. Every block
holds each trial once, every trial appears in every version once per display, and observers numbered in turn see
each trial first in each version equally often. ``conditions.csv`` gives each test stimulus's ``trial_index``,
``version_index`` and ``display_index`` and the rule (``order_rule``). Practice stimuli, with a browser experiment,
are other trials (:func:`kinencode.stimuli.select.practice_trials`), ``phase`` = ``practice``, never scored.

Display controls (:data:`CONTROLS`: inverted, reversed, duration_matched, scrambled) add a video of every stimulus,
``<stimulus>_<control>``, labelled by ``display`` in ``conditions.csv`` (``normal`` for the others) and the
manifest; each control is a Latin square of its own after the normal blocks. :mod:`kinencode.stimuli.readout`
reads what observers answered.
"""

from kinencode.stimuli.experiment import ExperimentConfig
from kinencode.stimuli.rank import CLOSENESS, Row, human_ranges, rank_trials, usable
from kinencode.stimuli.select import ALTERED_MIN, CONTROL_MAX, SELECTION_RULE, Clarity
from kinencode.stimuli.write import CONTROLS, STIMULUS_KIND, VIDEO_KINDS, check_export, export_stimuli

__all__ = ["ALTERED_MIN", "CLOSENESS", "CONTROLS", "CONTROL_MAX", "SELECTION_RULE", "STIMULUS_KIND", "VIDEO_KINDS",
           "Clarity", "ExperimentConfig", "Row", "check_export", "export_stimuli", "human_ranges",
           "rank_trials", "usable"]
