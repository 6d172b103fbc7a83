"""InsertHDMI expert: read the grasp angle from the imprint, stand the plug upright, find the slot by feel, push in."""

from __future__ import annotations

import cv2
import numpy as np

from envs.experts.base import ScriptedExpert
from envs.rotations import quat_to_mat, rotvec_to_quat
from envs.tasks.insert_hdmi import DEPTH_SUCCESS, SOCKET_TOP, TIP_LOCAL

# --- perception thresholds (named: re-tune when the gel's material model changes) ---------------
#: Indentation (mm) above which a pixel counts as in contact with the housing.
CONTACT_MM = 0.02
#: Fewest contact pixels (of both pads) for the imprint to count as felt; fewer: the prior.
MIN_BAND_PIXELS = 40
#: Fewest interior edge points (rows of a side edge, columns of the end face) for a line to be fitted.
MIN_EDGE_ROWS = 6
#: Fewest rows of band for its side edges to give its angle; a shorter band (the plug slid far into
#: the hand) gives it by its lower end face. Measured on 4283 imprints of free tips (seeds 0-299,
#: the sensor as merged at b431170): the side edges read the angle to 1.0-1.3 deg rms up to 5 mm of
#: slide, 2.1 deg at 5-7 mm, 2.9 at 7-9 mm and 3.9 beyond (near the palm their staircase hardly
#: follows the angle); the end face to 5-18 deg under 5 mm of slide (near the fingertip) but 1.4 deg at
#: 7-9 mm and 1.3 deg beyond. Switching at 22 rows (about 7 mm of slide): 1.6 deg at 7-9 mm, 1.3 beyond.
END_FACE_ROWS = 22
#: Growth (mm) of the plug's slip into the hand during one probe that means "the tip is stopped".
STOP_SLIP_MM = 0.9
#: Growth (mm) of the slip during the push that means the plug is jammed, while its tip is still in
#: the slot's mouth (above ``MOUTH_DEPTH``).
JAM_SLIP_MM = 2.0

# --- motion -------------------------------------------------------------------------------------
HOVER = 0.003  # m, the tip's height above the top face before each probe's descent
SLOW_ABOVE = 0.0015  # m: below this height of the tip above the top face the probe descends slowly
PROBE_SPEED = 0.05  # action units (0.5 mm a step) for the slow part of the descent
#: A probe decides "in the slot" once the tip (by the estimate) is this far below the top face (m)...
PROBE_BOTTOM = 0.0012
#: ...while it aims the tip this far below it (m): a blocked tip makes the plug slide into the hand.
PROBE_PUSH = 0.002
#: Most steps of a probe's slow descent before it counts as stopped (a tip caught on the chamfer).
PROBE_STEPS = 6
INSERT_DEPTH = DEPTH_SUCCESS + 0.006  # m below the top face: the push aims a little past success
#: Depth (m) of the slot's mouth, its 2 mm x 45 deg chamfer (the task's docstring). A tip below it (by
#: the estimate) is between the walls: the plug sliding into the hand there is the walls' friction
#: while the tip goes in (measured: 1.3-3.0 mm of slide in the first push steps of tips that went on
#: to succeed), not a jam, which holds the tip on the face or the chamfer.
MOUTH_DEPTH = 0.002
#: Probe points (m, x, y) relative to the nominal slot axis, in order. The chamfer and the clearance
#: catch a tip within about 2.5 mm of the slot's axis along each axis (measured at the probes' start,
#: seeds 0-399: 82-95 % of the probes within 2.5 mm go in, 40-75 % at 3-3.5 mm). Each blocked probe
#: slides the plug about 1.5 mm into the hand, and beyond about 12 mm the band leaves the pad and
#: nothing is read any more, so the order puts the likeliest points first: the centre (the nominal
#: axis, the blind expert's push), then the four diagonals at 3.5 mm (each covers a quadrant's
#: [1, 6] x [1, 6] mm of offset), then the axes at 4.5 mm (a slot near an axis). The ring of the
#: axes first took up to 9 probes for a slot in a corner (a quarter of the offsets).
PROBES = np.array(
    [[0.0, 0.0], [0.0035, 0.0035], [-0.0035, 0.0035], [0.0035, -0.0035], [-0.0035, -0.0035],
     [0.0045, 0.0], [-0.0045, 0.0], [0.0, 0.0045], [0.0, -0.0045]]
)


def band_edges(mask: np.ndarray):
    """Per row of a contact mask (rows, cols): (rows, left edges, right edges) of the rows with
    contact, edges in column units (pixel centres), NaN where the edge is cut by the pad's border."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return rows, np.empty(0), np.empty(0)
    sub = mask[rows]
    cols = mask.shape[1]
    left = sub.argmax(axis=1).astype(float)
    right = (cols - 1 - sub[:, ::-1].argmax(axis=1)).astype(float)
    left[left <= 0] = np.nan
    right[right >= cols - 1] = np.nan
    return rows, left, right


def read_band(depth: np.ndarray, pitch: tuple[float, float]):
    """The housing's imprint on one pad: (angle, end, n_pixels, n_rows), or None when nothing is felt.

    ``angle`` (rad, None where no line could be fitted): the band's turn on the pad, the plug's
    in-hand angle about the pads' normal (positive: the band runs towards higher columns nearer the
    palm). A band of at least ``END_FACE_ROWS`` rows gives it by straight-line fits of both side
    edges (rows where an edge meets the pad's border are left out), a shorter one by a fit of its
    lower end face (the first row with contact of each column inside the edges), which is turned by
    the same angle. ``end`` (mm along the rows from the pad's centre, positive towards the palm):
    where the housing's lower end face crosses the band, the first row with contact, averaged over
    the middle half of the band.
    """
    mask = depth > CONTACT_MM
    if int(mask.sum()) < MIN_BAND_PIXELS // 2:
        return None
    # The housing's imprint is the largest connected patch (anything else: not the band).
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=4)
    if count > 2:
        mask = labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    n = int(mask.sum())
    rows, left, right = band_edges(mask)
    both = np.isfinite(left) & np.isfinite(right)
    centre = float(np.median(0.5 * (left + right)[both])) if both.any() else mask.shape[1] / 2.0
    width = float(np.median((right - left)[both])) if both.any() else mask.shape[1] / 2.0
    cols = np.arange(int(round(centre - width / 4)), int(round(centre + width / 4)) + 1)
    cols = cols[(cols >= 0) & (cols < mask.shape[1])]
    firsts = [np.flatnonzero(mask[:, j])[0] for j in cols if mask[:, j].any()]
    first = float(np.mean(firsts)) if firsts else float(rows.min())
    end_mm = (first - mask.shape[0] / 2.0) * pitch[0]
    if rows.size >= END_FACE_ROWS:
        angle = _side_edges_angle(rows, left, right, pitch)
    else:
        angle = _end_face_angle(mask, left[both], right[both], pitch)
    return angle, end_mm, n, int(rows.size)


def _side_edges_angle(rows, left, right, pitch) -> float | None:
    """The band's angle (rad) from line fits of its side edges (per row: the edges' columns)."""
    body = rows > rows.min() + 2  # rows clear of the slanted end face
    slopes, weights = [], []
    for edge in (left, right):
        ok = body & np.isfinite(edge)
        if ok.sum() >= MIN_EDGE_ROWS:
            slopes.append(np.polyfit(rows[ok], edge[ok], 1)[0])
            weights.append(ok.sum())
    if not slopes:
        return None
    slope = float(np.average(slopes, weights=weights))  # columns per row
    return float(np.arctan(slope * pitch[1] / pitch[0]))


def _end_face_angle(mask, left, right, pitch) -> float | None:
    """The band's angle (rad) from a line fit of its lower end face: the first row with contact of
    each column strictly inside the side edges (``left``, ``right``: the edges of the rows that show
    both). A positive angle turns the end face towards the fingertip at higher columns."""
    if left.size == 0:
        return None
    inner = np.arange(int(np.ceil(np.median(left))) + 1, int(np.floor(np.median(right))))
    inner = inner[mask[:, inner].any(axis=0)]
    if inner.size < MIN_EDGE_ROWS:
        return None
    firsts = mask[:, inner].argmax(axis=0)
    slope = float(np.polyfit(inner, firsts, 1)[0])  # rows per column
    return float(np.arctan(-slope * pitch[0] / pitch[1]))


class InsertHDMIExpert(ScriptedExpert):
    """Phases:

    0. FEEL (step 0): read the grasp angle and where the housing's lower end lies on the pads from
       the imprint (``read_band``, both pads). Nothing felt (``touch=False``, or blank touch): the
       prior, 0° and the nominal grasp.
    1. ALIGN: turn the hand so that the plug, by the estimate, stands upright, and bring the tip
       3 mm above the probe point. The tip is free here, so the imprint is re-read every step: the
       plug turns and slides in the grasp on every contact, and the slide since step 0 (the band's
       lower end moving towards the palm) is the estimate's ``slip``.
    2. PROBE: descend (0.5 mm a step in the last 1.5 mm above the top face), aiming the tip 2 mm
       below the top face. If the tip, by the estimate, gets 1.2 mm below it, it is in the slot's
       mouth: go to 3. If instead the plug slides 0.9 mm into the hand (the imprint's end moves:
       the tip is held up by the receptacle's face; the arm is not held up, its error limit pushes
       far harder than the grasp holds), or the slow descent lasts 6 steps (caught on the
       chamfer), lift and go to 1 with the next probe point: the nominal slot axis (0, 0.02) m
       first (the panel's cutout, which the camera sees), then the four diagonals 3.5 mm from it
       along each axis, then the four points 4.5 mm from it on the axes (``PROBES``).
    3. INSERT: push towards 21 mm below the top face (4 mm a step at most), upright by the
       estimate; a plug that slides 2 mm into the hand while its tip stays in the slot's 2 mm mouth
       (jammed on the face or the chamfer) goes to the next probe.

    Touch-blind (``touch=False``) it never reads a ``tactile_*`` key: the angle stays 0°, no slide
    is ever felt, and the first probe at the nominal axis becomes the push. That is the best blind
    strategy here: a blind search cannot tell a blocked tip from an inserted one (the plug slides
    in the grasp; the hand is not held up), and each blocked full-depth push slides the plug ~15 mm
    into the hand, about the housing's grip length.

    Simulator state read: the nominal slot axis and the top face's height (``privileged_state``,
    what the camera sees), the pads' pixel pitch (sensor geometry), the hand's measured pose and its
    commanded target. Touch: ``tactile_depth_left`` and ``tactile_depth_right`` of the observation.
    """

    FEEL, ALIGN, PROBE, INSERT = range(4)

    def _plan(self) -> None:
        state = self.env.privileged_state()
        self.nominal = np.asarray(state["slot_nominal"], dtype=float)
        self.angle = 0.0  # in-hand angle estimate (rad)
        self.slip = 0.0  # the plug's displacement into the hand along its axis since reset (m)
        self.end0 = None  # band end at step 0 (mm)
        self.probe = 0
        self.probe_slip = 0.0

    # ----------------------------------------------------------------- perception
    def feel(self, obs) -> None:
        """Update the in-hand angle and slip estimates from the imprint (touch only from ``obs``)."""
        if not self.touch:
            return
        pitch = self.env.pads["left"].mm_per_pixel  # sensor geometry: mm per (row, col)
        keys = [f"tactile_depth_{side}" for side in ("left", "right")]
        if not all(k in obs for k in keys):
            return  # an env without touch (config.tactile=False): nothing felt
        reads = [read_band(obs[k], pitch) for k in keys]
        reads = [r for r in reads if r is not None]
        if sum(r[2] for r in reads) < MIN_BAND_PIXELS:
            return  # nothing felt: keep the estimate (the prior at first)
        angles = [r[0] for r in reads if r[0] is not None]
        if angles:
            self.angle = float(np.mean(angles))
        # A sideways load on the tip rolls the housing between the pads and lifts it off one pad
        # near its lower end (and off the other near the palm): the pad nearer the tip that still
        # touches the end shows where it is.
        end = float(min(r[1] for r in reads))
        if self.end0 is None:
            self.end0 = end
        # The band's end moves along the pad's rows by the slip's component along the finger.
        self.slip = (end - self.end0) / 1000.0 / max(np.cos(self.angle), 0.5)

    def tip_in_hand(self) -> np.ndarray:
        """The tip in the hand frame, by the estimate: turned by the angle, slid by the slip."""
        rot = _rot_y(self.angle)
        return rot @ (TIP_LOCAL + [0.0, 0.0, self.slip])

    def tip_estimate(self) -> np.ndarray:
        """Where the tip is, by the estimate (world)."""
        return self.env.hand_pos + quat_to_mat(self.env.hand_quat) @ self.tip_in_hand()

    def hand_target(self, tip_target):
        """Hand position and quaternion that put the plug (by the estimate) upright at ``tip_target``."""
        rot_wh = _rot_y(-self.angle)
        pos = np.asarray(tip_target) - rot_wh @ self.tip_in_hand()
        return pos, rotvec_to_quat(np.array([0.0, -self.angle, 0.0]))

    # ----------------------------------------------------------------- phases
    def goto(self, phase: int) -> None:
        self.phase = phase - 1
        self.next_phase()

    def stopped(self) -> bool:
        """Whether the tip is held up: the plug has slid into the hand during this probe (touch)."""
        return self.slip - self.probe_slip > STOP_SLIP_MM / 1000.0

    def act(self, obs) -> np.ndarray:
        if self.phase in (self.FEEL, self.ALIGN):
            self.feel(obs)  # the tip is free: the imprint shows the grasp, not a contact load
        if self.phase == self.FEEL:
            self.goto(self.ALIGN)
        point = self.nominal[:2] + PROBES[min(self.probe, len(PROBES) - 1)]
        if self.phase == self.ALIGN:
            target = np.array([*point, SOCKET_TOP + HOVER])
            pos, quat = self.hand_target(target)
            if self.at(pos, quat, tol=0.0015, rot_tol=0.02):
                self.goto(self.PROBE)
                self.probe_slip = self.slip
                self.slow_steps = 0
            else:
                return self.servo(pos, quat, 1.0)
        if self.phase == self.PROBE:
            self.feel(obs)
            tip = self.tip_estimate()
            slow = tip[2] < SOCKET_TOP + SLOW_ABOVE
            self.slow_steps = self.slow_steps + 1 if slow else 0
            if tip[2] < SOCKET_TOP - PROBE_BOTTOM:
                self.goto(self.INSERT)
                self.probe_slip = self.slip
            elif self.phase_steps > 0 and (self.stopped() or self.slow_steps > PROBE_STEPS):
                return self.next_probe(tip)
            else:
                speed = PROBE_SPEED if slow else 0.5
                return self.servo(*self.hand_target([*point, SOCKET_TOP - PROBE_PUSH]), 1.0, max_speed=speed)
        # INSERT: push down; a plug that slides into the hand while its tip stays in the mouth
        # (jammed on the face or the chamfer) goes back to probing.
        self.feel(obs)
        tip = self.tip_estimate()
        if self.slip - self.probe_slip > JAM_SLIP_MM / 1000.0 and tip[2] > SOCKET_TOP - MOUTH_DEPTH:
            return self.next_probe(tip)
        target = np.array([*point, SOCKET_TOP - INSERT_DEPTH])
        return self.servo(*self.hand_target(target), 1.0, max_speed=0.4)

    def next_probe(self, tip) -> np.ndarray:
        """Lift the tip back to the hover height and go to the next probe point."""
        self.probe = min(self.probe + 1, len(PROBES) - 1)
        self.goto(self.ALIGN)
        return self.servo(*self.hand_target([*tip[:2], SOCKET_TOP + HOVER]), 1.0)


def _rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
