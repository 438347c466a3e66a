"""The shake test (docs/design.md §9, docs/calibration.md round 4): one compiled model per object, one
trial per grasp pose.

Trial: place the object at inv(grasp) in the gripper frame; if the open gripper penetrates it
beyond a tolerance, stop (initial collision). Otherwise close the fingers (ramped position
targets, limited force) until both grip the object (touching, at rest, at the force limit; at most
`close_time`) and hold. Then disturb the grasp as a robot and gravity would: the arm shakes the
hand along the approach axis and turns it about the x line through the pad centre, within the
arm's Cartesian limits (`sim/envelope.py`), and the object is tugged by its own weight in each
of `tug_directions` (hand frame) in turn; settle. Gravity is off throughout: no direction is
special between the tugs. The grasp is held iff both fingers still touch the object and it
moved in the hand by less than `max_slip_rotation` / `max_slip_translation` over the
disturbances. A trial stops as soon as its outcome is decided: fingers shut on nothing, object
out of touch for `lost_time`, or a NaN / runaway velocity (=> unstable, never an exception).

Speed without changing a label: gravity is off, so until a finger reaches the object nothing but
the hand moves. The hand's own closing motion is simulated once per model (`_FreeClosing`), and a
trial whose fingers start clear of the object begins from that recorded state at the last step at
which neither finger can have reached it yet (`_skip_free_closing`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from opengraspgen import se3
from opengraspgen.config import stable_hash, to_dict
from opengraspgen.grippers.description import GripperDescription
from opengraspgen.grippers.user_mjcf import model_file
from opengraspgen.io import file_sha256
from opengraspgen.outcomes import Outcome
from opengraspgen.provenance import code_digest
from opengraspgen.sim.envelope import check_envelope
from opengraspgen.sim.model import ModelIndex, SimObject, build_model
from opengraspgen.sim.params import TUG_DIRECTIONS, SimParams

# What a contact between two geoms is, as bit flags (gripper geoms only ever touch object geoms,
# see model._GRIPPER_BITS): the +x finger, the -x finger or the palm on the object.
_FPOS, _FNEG, _PALM = 1, 2, 4

# A finger within this of its closed stop is "shut" (m): it cannot be pressing on anything.
_SHUT_EPS = 0.0005

# A closing that skips free space stops this far (m) short of where a finger could first touch
# the object (covers the hand's micrometre sway on its weld and GJK's 1e-6 m tolerance).
_SKIP_MARGIN = 0.00025


class Trial(NamedTuple):
    """One trial's result (a row of `TrialBatch`)."""

    outcome: int  # Outcome code
    closing_linear: float  # m
    closing_angular: float  # rad
    shaking_linear: float  # m, NaN if the trial never reached the disturbances
    shaking_angular: float  # rad, likewise
    initial_penetration: float  # m
    steps: int  # physics steps simulated


@dataclass
class TrialBatch:
    """Results of `ShakeSimulator.run`, one entry per pose."""

    outcome: np.ndarray  # (N,) int8 Outcome codes
    closing_linear: np.ndarray  # (N,) m, mesh-origin motion relative to the hand while closing
    closing_angular: np.ndarray  # (N,) rad
    shaking_linear: np.ndarray  # (N,) m, NaN if the trial never reached the shake
    shaking_angular: np.ndarray  # (N,) rad, NaN likewise
    initial_penetration: np.ndarray  # (N,) m, deepest open-gripper penetration at t=0 (0 if none)
    steps: np.ndarray  # (N,) int32 physics steps simulated

    @property
    def label(self) -> np.ndarray:
        return self.outcome == int(Outcome.HELD)

    @staticmethod
    def empty(n: int) -> TrialBatch:
        nan = lambda: np.full(n, np.nan)
        return TrialBatch(
            np.zeros(n, np.int8), nan(), nan(), nan(), nan(), np.zeros(n), np.zeros(n, np.int32)
        )


def sim_params_hash(gripper: GripperDescription, params: SimParams) -> str:
    """Identity of the labelling protocol: gripper geometry, every simulator parameter, the
    simulator's code and the MuJoCo release that runs it. Labels of another identity are not
    mixed with ours (`resimulate` refuses them): a MuJoCo upgrade alone moves labels (4.0.1 ->
    4.1.0 changes 2000 ACRONYM-mug labels from kappa 0.537 to 0.405)."""
    # fields that are None (`cup` of a parallel jaw) are left out: adding an optional field to the
    # description does not change the identity of the protocols that do not use it
    g = {
        k: v for k, v in to_dict(gripper).items() if k not in ("source", "extra") and v is not None
    }
    ident = {
        "gripper": g,
        "sim": to_dict(params),
        "version": 2,
        "mujoco": mujoco.__version__,
        "code": code_digest("opengraspgen.sim"),
    }
    xml = model_file(gripper)
    if xml is not None:  # a user's MuJoCo hand: its mjcf block and the model file's bytes
        ident["mjcf"] = {
            "block": gripper.extra["mjcf"],
            "file_sha256": file_sha256(xml) if xml.is_file() else "",
        }
    return stable_hash(ident)


@dataclass(frozen=True)
class _Schedule:
    """Step counts of each phase and the shake waveform, precomputed from the params."""

    n_close: int
    n_hold: int
    n_trans: int
    n_rot: int
    n_tug: int  # steps of one tug (ramp up, hold, ramp down)
    n_tugs: int  # number of tugs
    n_settle: int

    @property
    def n_total(self) -> int:
        return (
            self.n_close
            + self.n_hold
            + self.n_trans
            + self.n_rot
            + self.n_tug * self.n_tugs
            + self.n_settle
        )


def _schedule(p: SimParams) -> _Schedule:
    n = lambda t: int(round(t / p.timestep))
    return _Schedule(
        n(p.close_time),
        n(p.hold_time),
        n(p.shake_translation_cycles / p.shake_translation_frequency)
        if p.shake_translation_cycles
        else 0,
        n(p.shake_rotation_cycles / p.shake_rotation_frequency) if p.shake_rotation_cycles else 0,
        n(2 * p.tug_ramp_time + p.tug_hold_time),
        len(p.tug_directions) if p.tug_acceleration > 0 else 0,
        n(p.settle_time),
    )


def _out_and_back(amplitude: float, frequency: float, t: np.ndarray) -> np.ndarray:
    """x(t) = A (1 - cos 2 pi f t) / 2: starts and ends at rest (sim/envelope.py's peaks)."""
    return amplitude * 0.5 * (1.0 - np.cos(2 * np.pi * frequency * t))


def _tug_profile(p: SimParams, n: int) -> np.ndarray:
    """Share of the full tug force at each of the n steps of one tug: raised-cosine ramp up,
    hold, raised-cosine ramp down."""
    t = np.arange(1, n + 1) * p.timestep
    r, h = p.tug_ramp_time, p.tug_hold_time
    w = np.ones(n)
    if r > 0:
        up, down = t < r, t > r + h
        w[up] = 0.5 * (1 - np.cos(np.pi * t[up] / r))
        w[down] = 0.5 * (1 + np.cos(np.pi * np.clip(t[down] - r - h, 0, r) / r))
    return w


@dataclass(frozen=True)
class _FreeClosing:
    """The hand's state after k closing steps (row k) when its fingers touch nothing."""

    qpos: np.ndarray  # (n_close + 1, nq)
    qvel: np.ndarray  # (n_close + 1, nv)
    warmstart: np.ndarray  # (n_close + 1, nv) solver warm start
    time: np.ndarray  # (n_close + 1,)
    travel: np.ndarray  # (n_close + 1, 2) m, each finger's slide so far (running maximum)
    hand_qpos: np.ndarray  # (nq,) bool: the entries a skip copies (all but the object's)
    hand_dof: np.ndarray  # (nv,) bool


def _pair_kinds(ngeom: int, ix: ModelIndex) -> np.ndarray:
    """(ngeom, ngeom) table of contact kinds (_FPOS, _FNEG, _PALM; 0 = not gripper-object)."""
    kind = np.zeros((ngeom, ngeom), np.uint8)
    for flag, geoms in (
        (_FPOS, ix.finger_geoms[0]),
        (_FNEG, ix.finger_geoms[1]),
        (_PALM, ix.palm_geoms),
    ):
        kind[np.ix_(geoms, ix.object_geoms)] = flag
        kind[np.ix_(ix.object_geoms, geoms)] = flag
    return kind


def _relative_pose(d: mujoco.MjData, ix: ModelIndex) -> np.ndarray:
    """Object frame in the hand frame (4, 4)."""
    H = se3.make_pose(d.xmat[ix.hand_body].reshape(3, 3), d.xpos[ix.hand_body])
    O = se3.make_pose(d.xmat[ix.object_body].reshape(3, 3), d.xpos[ix.object_body])
    return se3.invert_pose(H) @ O


def _motion(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Translation of the mesh origin and rotation angle between two relative poses."""
    lin = float(np.linalg.norm(b[:3, 3] - a[:3, 3]))
    ang = float(se3.rotation_angle(a[:3, :3].T @ b[:3, :3]))
    return lin, ang


class ShakeSimulator:
    """Shake-tests grasps of one object; the model is compiled once, in the constructor.

    `skip_free_closing=False` simulates every closing step (the same labels, slower; tests
    compare the two)."""

    def __init__(
        self,
        gripper: GripperDescription,
        params: SimParams,
        obj: SimObject,
        skip_free_closing: bool = True,
    ):
        self.gripper, self.params, self.obj = gripper, params, obj
        check_envelope(gripper, params)
        self.model, self.ix = build_model(gripper, params, obj)
        self.data = mujoco.MjData(self.model)
        self.sched = _schedule(params)
        self._pair_kind = _pair_kinds(self.model.ngeom, self.ix)
        self._badqacc = self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC]  # a live view
        self._shut = gripper.max_opening / 2 - _SHUT_EPS
        # Aim past the closed stop so a blocked finger pushes with the full force limit.
        self._ctrl_max = gripper.max_opening / 2 + params.finger_force_limit / params.finger_kp
        self._pad_centre = np.array([0.0, 0.0, gripper.depth])
        self._mocap = self._mocap_track()
        self._ctrl, self._n_ramp = self._ctrl_track()
        self._free = self._free_closing() if skip_free_closing else None

    # --- the hand's scripted motion -------------------------------------------------------
    def _mocap_track(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For every step after the hold: mocap position (T, 3), quaternion (T, 4) and the
        force on the object's centre of mass (T, 3), world = hand frame at rest."""
        p, s = self.params, self.sched
        dt = p.timestep
        t_tr = np.arange(1, s.n_trans + 1) * dt
        pos_tr = np.zeros((s.n_trans, 3))
        pos_tr[:, 2] = _out_and_back(
            p.shake_translation_amplitude, p.shake_translation_frequency, t_tr
        )
        t_rot = np.arange(1, s.n_rot + 1) * dt
        ang = _out_and_back(p.shake_rotation_amplitude, p.shake_rotation_frequency, t_rot)
        R = se3.so3_exp(ang[:, None] * np.array([1.0, 0.0, 0.0]))
        # rotate about the x line through the pad centre c: x -> R (x - c) + c
        pos_rot = self._pad_centre - R @ self._pad_centre
        n_still = s.n_tug * s.n_tugs + s.n_settle
        pos = np.concatenate([pos_tr, pos_rot, np.zeros((n_still, 3))])
        still = np.tile([1.0, 0, 0, 0], (n_still, 1))
        quat = np.concatenate([np.tile([1.0, 0, 0, 0], (s.n_trans, 1)), se3.mat_to_quat(R), still])
        force = np.zeros((len(pos), 3))
        if s.n_tugs:
            w = _tug_profile(p, s.n_tug)
            weight = float(self.model.body_mass[self.ix.object_body]) * p.tug_acceleration
            k0 = s.n_trans + s.n_rot
            for i, name in enumerate(p.tug_directions):
                a = k0 + i * s.n_tug
                force[a : a + s.n_tug] = weight * w[:, None] * np.asarray(TUG_DIRECTIONS[name])
        return pos, quat, force

    def _ctrl_track(self) -> tuple[list[float], int]:
        """Finger target before every step (ramped at closing_speed up to past the closed stop),
        and the number of steps after which it no longer changes."""
        p, s = self.params, self.sched
        n = s.n_close + s.n_hold + len(self._mocap[0])  # the longest trial
        ctrl = [min(p.closing_speed * (step + 1) * p.timestep, self._ctrl_max) for step in range(n)]
        n_ramp = next((k + 1 for k, c in enumerate(ctrl) if c == self._ctrl_max), n)
        return ctrl, n_ramp

    def _free_closing(self) -> _FreeClosing:
        """Run a trial's depenetration and closing with the object out of reach (1 km away, at
        rest: no gravity), recording the state after every closing step."""
        s, m, ix = self.sched, self.model, self.ix
        d = mujoco.MjData(m)
        self._reset(
            se3.make_pose(np.eye(3), [-1000.0, 0.0, 0.0]), d
        )  # gripper base in the object frame
        self._depenetrate(d)
        rows = [(d.qpos.copy(), d.qvel.copy(), d.qacc_warmstart.copy(), d.time)]
        for step in range(s.n_close):
            d.ctrl[:] = self._ctrl[step]
            mujoco.mj_step(m, d)
            rows.append((d.qpos.copy(), d.qvel.copy(), d.qacc_warmstart.copy(), d.time))
        qpos, qvel, warm, time = (np.array(c) for c in zip(*rows))
        travel = np.maximum.accumulate(qpos[:, list(ix.finger_qpos)], axis=0)
        hand_qpos = np.ones(m.nq, bool)
        hand_qpos[ix.object_qpos : ix.object_qpos + 7] = False
        hand_dof = np.ones(m.nv, bool)
        hand_dof[ix.object_dof : ix.object_dof + 6] = False
        return _FreeClosing(qpos, qvel, warm, time, travel, hand_qpos, hand_dof)

    def _skip_free_closing(self) -> int:
        """Jump the hand to the recorded free closing at the last step at which neither finger can
        have reached the object: a finger slid by s moves no closer than s, so it cannot touch
        before it has slid its distance to the object. Returns the step to continue from."""
        f, m, d, ix = self._free, self.model, self.data, self.ix
        # a contact starts once the surfaces are within the contact margin (the pads' skin)
        skin = self.params.contact_margin + _SKIP_MARGIN
        reach = max(f.travel[-1]) + skin
        gaps = [
            min(
                mujoco.mj_geomDistance(m, d, int(a), int(b), reach, None)
                for a in geoms
                for b in ix.object_geoms
            )
            for geoms in ix.finger_geoms
        ]
        k = min(
            int(np.searchsorted(f.travel[:, i], gaps[i] - skin, side="right")) - 1 for i in range(2)
        )
        k = max(k, 0)  # row 0: after the depenetration steps, before closing
        d.qpos[f.hand_qpos] = f.qpos[k, f.hand_qpos]
        d.qvel[f.hand_dof] = f.qvel[k, f.hand_dof]
        d.qacc_warmstart[f.hand_dof] = f.warmstart[k, f.hand_dof]
        d.time = f.time[k]
        d.ctrl[:] = self._ctrl[k - 1] if k else 0.0
        return k

    # --- per-trial helpers --------------------------------------------------------------
    def _reset(self, pose: np.ndarray, d: mujoco.MjData | None = None) -> None:
        m, ix = self.model, self.ix
        d = self.data if d is None else d
        mujoco.mj_resetData(m, d)
        inv = se3.invert_pose(pose)
        d.qpos[ix.object_qpos : ix.object_qpos + 3] = inv[:3, 3]
        d.qpos[ix.object_qpos + 3 : ix.object_qpos + 7] = se3.mat_to_quat(inv[:3, :3])
        d.mocap_pos[0] = 0.0
        d.mocap_quat[0] = (1.0, 0.0, 0.0, 0.0)
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)

    def _contact_kinds(self) -> np.ndarray:
        """Kind flags (_FPOS, _FNEG, _PALM; 0 = not gripper-object) of the current contacts."""
        g = self.data.contact.geom
        return self._pair_kind[g[:, 0], g[:, 1]]

    def _touch(self) -> tuple[bool, bool]:
        """(+x finger touches the object, -x finger touches the object)."""
        if self.data.ncon == 0:
            return False, False
        kinds = int(np.bitwise_or.reduce(self._contact_kinds()))
        return bool(kinds & _FPOS), bool(kinds & _FNEG)

    def _penetration(self) -> float:
        """Deepest gripper-object penetration (m, 0 if none)."""
        d = self.data
        if d.ncon == 0:
            return 0.0
        return float(np.max(-d.contact.dist[self._contact_kinds() > 0], initial=0.0))

    def _depenetrate(self, d: mujoco.MjData | None = None) -> None:
        """Resolve a shallow overlap of the open gripper with the convex parts (CoACD hulls bulge
        a few mm past the exact surface that the candidates were checked against): step with the
        fingers open and take the object's velocity away after every step, so the overlap moves
        the object to a touching pose instead of launching it (a 13 g mug leaves at ~1 m/s)."""
        d = self.data if d is None else d
        ix = self.ix
        for _ in range(self.params.depenetration_steps):
            mujoco.mj_step(self.model, d)
            d.qvel[ix.object_dof : ix.object_dof + 6] = 0.0
            d.qvel[ix.finger_dof[0]] = d.qvel[ix.finger_dof[1]] = 0.0

    def _unstable(self) -> bool:
        """MuJoCo reset a bad acceleration, a NaN / inf, or a speed above max_speed."""
        d = self.data
        if self._badqacc.number > 0:
            return True
        v = d.qvel
        hi, lo = v.max(), v.min()  # NaN propagates into both
        if not (-self.params.max_speed <= lo and hi <= self.params.max_speed):
            return True
        return not np.isfinite(d.qpos.sum())

    def _fingers_shut(self) -> bool:
        q = self.data.qpos
        return q[self.ix.finger_qpos[0]] > self._shut and q[self.ix.finger_qpos[1]] > self._shut

    # --- one trial ----------------------------------------------------------------------
    def _gripping(self) -> bool:
        """Both fingers at rest and pushing with the full force limit: closing can change
        nothing more (except through the slow creep the hold phase still lets happen)."""
        d, ix, p = self.data, self.ix, self.params
        v = max(abs(d.qvel[ix.finger_dof[0]]), abs(d.qvel[ix.finger_dof[1]]))
        return v < p.stall_speed and bool(
            np.abs(d.actuator_force).min() >= 0.999 * p.finger_force_limit
        )

    def _close(self, step: int) -> tuple[int | None, int, bool]:
        """Closing phase, from `step`: ramp the finger targets until both fingers grip the
        object (at rest, full force, both touching) for two checks in a row, or `close_time`.
        Returns (outcome if the trial ended here, step, object ever touched)."""
        p, s, d, m = self.params, self.sched, self.data, self.model
        ever, still = False, 0
        ctrl, n_ramp, every, n_close, mj_step = (
            self._ctrl,
            self._n_ramp,
            p.check_every,
            s.n_close,
            mujoco.mj_step,
        )
        while step < n_close:
            if step < n_ramp:
                d.ctrl[:] = ctrl[step]
            mj_step(m, d)
            step += 1
            if step % every and step != n_close:
                continue
            if self._unstable():
                return int(Outcome.UNSTABLE), step, ever
            tpos, tneg = self._touch()
            ever |= tpos or tneg
            if self._fingers_shut():
                return int(Outcome.LOST_DURING_CLOSING if ever else Outcome.NO_CONTACT), step, ever
            still = still + 1 if (tpos and tneg and self._gripping()) else 0
            if still >= 2:
                break
        return None, step, ever

    def _trial(self, pose: np.ndarray) -> Trial:
        p, s, d, m = self.params, self.sched, self.data, self.model
        self._reset(pose)
        pen = self._penetration()
        if pen > p.penetration_tolerance:
            return Trial(int(Outcome.INITIAL_COLLISION), np.nan, np.nan, np.nan, np.nan, pen, 0)
        if self._free is not None and d.ncon == 0:
            # nothing touches at t = 0, so nothing but the hand moves until a finger arrives:
            # continue from the recorded free closing (its depenetration steps moved nothing)
            rel0 = self._relative_pose(d)
            start = self._skip_free_closing()
            offset = start  # steps skipped, not simulated
        else:
            self._depenetrate()
            rel0 = self._relative_pose(d)
            start, offset = 0, -p.depenetration_steps  # the depenetration steps were simulated
        out, step, ever_touched = self._close(start)
        if out is not None:
            lin, ang = (
                _motion(rel0, self._relative_pose(d))
                if out != int(Outcome.UNSTABLE)
                else (np.nan, np.nan)
            )
            return Trial(out, lin, ang, np.nan, np.nan, pen, step - offset)
        lost_checks = max(1, int(round(p.lost_time / (p.timestep * p.check_every))))
        track_pos, track_quat, track_force = self._mocap
        closed_at = step + s.n_hold  # closing (ended early once gripping) + hold
        n_total = closed_at + len(track_pos)
        untouched, rel_shake0, cl = 0, None, (np.nan, np.nan)
        # the per-step work of the loop below is kept to plain indexing: it runs ~300 times a trial
        ctrl, n_ramp, every, mj_step = self._ctrl, self._n_ramp, p.check_every, mujoco.mj_step
        mocap_pos, mocap_quat = d.mocap_pos, d.mocap_quat  # views into d
        force = d.xfrc_applied[self.ix.object_body]  # a view: the first 3 entries are the force
        while step < n_total:
            if step < n_ramp:  # the target stays where it is once ramped to the end
                d.ctrl[:] = ctrl[step]
            if step >= closed_at:
                k = step - closed_at
                mocap_pos[0] = track_pos[k]
                mocap_quat[0] = track_quat[k]
                force[:3] = track_force[k]
            mj_step(m, d)
            step += 1
            if step == closed_at:
                rel_shake0 = self._relative_pose(d)
                cl = _motion(rel0, rel_shake0)
            if (step - closed_at) % every and step != closed_at and step != n_total:
                continue
            if self._unstable():
                return Trial(
                    int(Outcome.UNSTABLE), np.nan, np.nan, np.nan, np.nan, pen, step - offset
                )
            tpos, tneg = self._touch()
            ever_touched |= tpos or tneg
            if step <= closed_at:
                if self._fingers_shut() or (step == closed_at and not (tpos and tneg)):
                    out = Outcome.LOST_DURING_CLOSING if ever_touched else Outcome.NO_CONTACT
                    lin, ang = _motion(rel0, self._relative_pose(d))
                    return Trial(int(out), lin, ang, np.nan, np.nan, pen, step - offset)
                continue
            untouched = 0 if (tpos or tneg) else untouched + 1
            if untouched >= lost_checks or self._fingers_shut() or step == n_total:
                held = tpos and tneg and not self._fingers_shut()
                sl, sa = _motion(rel_shake0, self._relative_pose(d))
                if held and p.max_slip_rotation is not None:
                    held = sa < p.max_slip_rotation
                if held and p.max_slip_translation is not None:
                    held = sl < p.max_slip_translation
                out = Outcome.HELD if held and step == n_total else Outcome.DROPPED_DURING_SHAKE
                return Trial(int(out), cl[0], cl[1], sl, sa, pen, step - offset)
        raise AssertionError("unreachable: the loop returns at the last step")

    def _relative_pose(self, d: mujoco.MjData) -> np.ndarray:
        return _relative_pose(d, self.ix)

    def run(self, poses: np.ndarray) -> TrialBatch:
        """Shake-test poses (N, 4, 4) of the gripper base in the object mesh frame."""
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise ValueError(f"poses must have shape (N, 4, 4), got {poses.shape}")
        out = TrialBatch.empty(len(poses))
        for i, pose in enumerate(poses):
            if not np.all(np.isfinite(pose)):
                out.outcome[i] = int(Outcome.UNSTABLE)
                continue
            r = self._trial(pose)
            out.outcome[i] = r.outcome
            out.closing_linear[i], out.closing_angular[i] = r.closing_linear, r.closing_angular
            out.shaking_linear[i], out.shaking_angular[i] = r.shaking_linear, r.shaking_angular
            out.initial_penetration[i] = r.initial_penetration
            out.steps[i] = r.steps
        return out
