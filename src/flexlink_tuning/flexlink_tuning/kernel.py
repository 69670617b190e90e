"""Compiled closed-loop episode kernel: the batch tuner's hot path (numba).

:func:`simulate_cases` runs the episode loop of :func:`flexlink_control.episode.simulate_episode`
(docs/DESIGN.md "One tick": sense, eq. 4.1 controller, amplifier, ZOH plant step with the
voltage compliance and the hard stops) for many batches of arms at once, each batch ("case") with
its own plant, amplifier, gains, setpoint and command delay, in one compiled loop over
``sum(B)`` rows (``numba.prange``: rows are independent, spread over the cores).

One definition of every rule: the kernel holds no physical number of its own. It takes every
matrix and constant from the very objects the numpy path steps (``Plant.step_constants``,
``TipFeedbackController.step_constants``, ``Amplifier.step_constants``), starts an episode
through the same :func:`~flexlink_control.episode.prepare_episode`, draws the sensor noise from
the plant's own generator (the same numbers in the same order), computes the limit flags after
the loop with ``Plant.at_low_limit/at_high_limit`` and leaves the controller, amplifier and
plant in the state the numpy loop leaves them. The numpy path stays the reference:
``tests/tuning/test_kernel.py`` checks every recorded field and the final state against it (to
1e-12 relative: the compiled dot products sum in another order than BLAS).

The arithmetic per tick and row follows the numpy code operation for operation (same
association, no fast-math), so only the dot products' summation order differs.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from flexlink_control.episode import EpisodeRecord, prepare_episode, resolve_fields
from flexlink_control.tip_feedback import ControlError, TipFeedbackController
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.plant import Plant
from numpy.typing import NDArray

__all__ = ["EpisodeCase", "set_threads", "simulate_cases", "simulate_episode_kernel"]

FloatArray = NDArray[np.float64]

# per-case scalar constants: column indices of the (C, _NC) float array
(
    _GTH,
    _LOW,
    _HIGH,
    _CUR,
    _IMAX,
    _RES,
    _FLOOR,
    _LSB,
    _HALF,
    _VPS,
    _KDEFL,
    _NSTD,
    _B0,
    _A1,
    _ULIM,
    _ACUR,
    _GI,
    _PEAK,
    _CONT,
    _CONT2,
    _DECAY,
    _GV,
    _VMAX,
    _NOISE,
    _FC,
    _GTAU,
    _GTAUTH,
) = range(27)
_NC = 27

# recorded fields (bit of the `rec` mask, row of the (F, R, T) float output)
_FLOAT_FIELDS = (
    "encoder_angle_rad",
    "bridge_voltage_v",
    "sg_tip_deflection_m",
    "command_v",
    "drive",
    "hub_angle_rad",
    "hub_rate_rad_s",
    "tip_deflection_m",
    "tip_position_m",
    "armature_current_a",
)
_TRUTH = _FLOAT_FIELDS[5:]  # = Plant.TRUTH_OUTPUTS, in order


#: numba's default (workqueue) threading layer refuses concurrent parallel calls from several
#: Python threads; calls are serialized here (each one uses every kernel thread anyway).
_CALL_LOCK = threading.Lock()

#: Rows stepped together by one thread: their ticks are independent chains, so the CPU
#: overlaps their latencies (one row alone is a chain of dependent divisions and sums).
LANES = 8


@numba.njit(parallel=True, cache=True, fastmath=False, nogil=True)
def _kernel(  # noqa: PLR0917 (one compiled loop: plain arrays in)
    n_ticks: int,
    block_case: NDArray[np.int64],
    block_start: NDArray[np.int64],
    block_len: NDArray[np.int64],
    case_lag: NDArray[np.int64],
    n_st: NDArray[np.int64],
    cst: FloatArray,
    w_all: FloatArray,
    gamma: FloatArray,
    gamma_tau: FloatArray,
    pos_proj: FloatArray,
    vel_proj: FloatArray,
    rate_row: FloatArray,
    sense_cols: FloatArray,
    truth_cols: FloatArray,
    row_const: FloatArray,
    x0: FloatArray,
    noise: FloatArray,
    want_float: NDArray[np.bool_],
    want_counts: bool,
    want_sat: bool,
    want_theta: bool,
    out_f: FloatArray,
    out_counts: NDArray[np.int64],
    out_sat: NDArray[np.bool_],
    out_theta: FloatArray,
    state: FloatArray,
    bad_count: NDArray[np.int64],
    limited: NDArray[np.bool_],
    friction: FloatArray,
    err_tick: NDArray[np.int64],
) -> None:
    """Run ``n_ticks`` ticks for every row (see the module docstring for the rules).

    Rows come in blocks of at most :data:`LANES` rows of one case. ``row_const`` (R, 4):
    setpoint, -kp, kd, kf; ``state`` (R, 5) in/out: hub rate, tip rate, last angle, last
    deflection, thermal. Outputs are row-major (R, T) (``out_f`` (F, R, T)). Per row, every
    operation is the numpy code's, in its order (the sums over states run over k ascending).
    """
    nmax = x0.shape[1]
    ncol = nmax + 2
    n_blocks = block_case.shape[0]
    for bl in numba.prange(n_blocks):
        c = block_case[bl]
        r0 = block_start[bl]
        nl = block_len[bl]
        n = n_st[c]
        k_lag = case_lag[c]
        wc = w_all[c]
        sc = sense_cols[c]
        tc = truth_cols[c]
        x = np.zeros((nmax, LANES))
        for ln in range(nl):
            for k in range(nmax):
                x[k, ln] = x0[r0 + ln, k]
        xn = np.zeros((ncol, LANES))
        pend = np.zeros((max(k_lag, 1), LANES))
        slot = 0
        th = np.zeros(LANES)
        vo = np.zeros(LANES)
        dv = np.zeros(LANES)
        gth, low, high = cst[c, _GTH], cst[c, _LOW], cst[c, _HIGH]
        is_cur, imax = cst[c, _CUR] != 0.0, cst[c, _IMAX]
        res, floor_q, lsb, half = cst[c, _RES], cst[c, _FLOOR] != 0.0, cst[c, _LSB], cst[c, _HALF]
        vps, k_defl, nstd = cst[c, _VPS], cst[c, _KDEFL], cst[c, _NSTD]
        has_noise = cst[c, _NOISE] != 0.0
        b0, a1, ulim = cst[c, _B0], cst[c, _A1], cst[c, _ULIM]
        minus_a1 = -a1
        amp_cur, gi, peak, cont = cst[c, _ACUR] != 0.0, cst[c, _GI], cst[c, _PEAK], cst[c, _CONT]
        cont2, decay, gv, vmax = cst[c, _CONT2], cst[c, _DECAY], cst[c, _GV], cst[c, _VMAX]
        one_m_decay = 1.0 - decay
        fc, g_tau, gt_theta = cst[c, _FC], cst[c, _GTAU], cst[c, _GTAUTH]
        tau_last = np.zeros(LANES)
        sp = np.zeros(LANES)
        neg_kp = np.zeros(LANES)
        kd = np.zeros(LANES)
        kf = np.zeros(LANES)
        rate = np.zeros(LANES)
        tip_rate = np.zeros(LANES)
        p_th = np.zeros(LANES)
        p_y = np.zeros(LANES)
        thermal = np.zeros(LANES)
        n_bad = np.zeros(LANES, dtype=np.int64)
        lim_flag = np.zeros(LANES, dtype=np.bool_)
        for ln in range(nl):
            r = r0 + ln
            sp[ln], neg_kp[ln], kd[ln], kf[ln] = (
                row_const[r, 0],
                row_const[r, 1],
                row_const[r, 2],
                row_const[r, 3],
            )
            rate[ln], tip_rate[ln], p_th[ln], p_y[ln] = (
                state[r, 0],
                state[r, 1],
                state[r, 2],
                state[r, 3],
            )
            thermal[ln] = state[r, 4]
        for j in range(n_ticks):
            # --- sensors (Plant.sense_arrays): theta, volts = x @ sense_cols ---
            for ln in range(LANES):
                th[ln] = 0.0
                vo[ln] = 0.0
            for k in range(n):
                s0 = sc[k, 0]
                s1 = sc[k, 1]
                for ln in range(LANES):
                    th[ln] += x[k, ln] * s0
                    vo[ln] += x[k, ln] * s1
            # --- ground truth (Plant.truth_outputs), before the step changes x ---
            if want_theta:
                for m in range(5):
                    if m == 0 or want_float[5 + m]:
                        for ln in range(nl):
                            acc = 0.0
                            for k in range(n):
                                acc += x[k, ln] * tc[k, m]
                            if m == 0:
                                out_theta[r0 + ln, j] = acc
                            if want_float[5 + m]:
                                out_f[5 + m, r0 + ln, j] = acc
            for ln in range(nl):
                r = r0 + ln
                ratio = th[ln] / res
                q = np.floor(ratio) if floor_q else np.rint(ratio)
                cnt = np.int64(q)
                v = vo[ln]
                if has_noise:
                    v = v + nstd * noise[r, j]
                code = np.rint(v / lsb)
                # explicit comparisons, as np.maximum / np.minimum: a NaN stays NaN
                if code < -half:  # noqa: PLR1730
                    code = -half
                if code > half - 1.0:  # noqa: PLR1730
                    code = half - 1.0
                sampled = code * lsb
                defl = (sampled / vps) * k_defl
                angle = np.float64(cnt) * res
                if not math.isfinite(defl) and err_tick[r] < 0:
                    err_tick[r] = j  # the numpy controller raises here
                # --- eq. 4.1 (TipFeedbackController._step_core) ---
                rt = rate[ln] * minus_a1 + b0 * (angle - p_th[ln])
                tr = tip_rate[ln] * minus_a1 + b0 * (defl - p_y[ln])
                rate[ln] = rt
                tip_rate[ln] = tr
                p_th[ln] = angle
                p_y[ln] = defl
                u = neg_kp[ln] * (angle - sp[ln]) - kd[ln] * rt
                u -= kf[ln] * tr
                if u < -ulim:  # noqa: PLR1730 (NaN kept)
                    u = -ulim
                if u > ulim:  # noqa: PLR1730
                    u = ulim
                # --- amplifier (Amplifier.drive_of / apply) ---
                cmd = u
                if not math.isfinite(cmd):
                    n_bad[ln] += 1
                    cmd = 0.0
                if amp_cur:
                    lim = cont if thermal[ln] > cont2 else peak
                    raw = gi * cmd
                    d = raw
                    if d < -lim:  # noqa: PLR1730
                        d = -lim
                    if d > lim:  # noqa: PLR1730
                        d = lim
                    thermal[ln] = decay * thermal[ln] + one_m_decay * (d * d)
                else:
                    raw = gv * cmd
                    d = raw
                    if d < -vmax:  # noqa: PLR1730
                        d = -vmax
                    if d > vmax:  # noqa: PLR1730
                        d = vmax
                if want_float[0]:
                    out_f[0, r, j] = angle
                if want_counts:
                    out_counts[r, j] = cnt
                if want_float[1]:
                    out_f[1, r, j] = sampled
                if want_float[2]:
                    out_f[2, r, j] = defl
                if want_float[3]:
                    out_f[3, r, j] = u
                if want_float[4]:
                    out_f[4, r, j] = d
                if want_sat:
                    out_sat[r, j] = d != raw
                # --- command delay: the plant applies d_{j - lag} ---
                if k_lag == 0:
                    dv[ln] = d
                else:  # ring buffer: slot j mod lag holds d_{j - lag}
                    dv[ln] = pend[slot, ln]
                    pend[slot, ln] = d
            if k_lag > 0:
                slot += 1
                if slot == k_lag:
                    slot = 0
            # --- plant step (Plant.step_batch): x @ W = [Phi x | emf current | theta(Phi x)]
            for i in range(ncol):
                for ln in range(LANES):
                    xn[i, ln] = 0.0
            for k in range(n):
                for i in range(ncol):
                    wki = wc[k, i]
                    for ln in range(LANES):
                        xn[i, ln] += x[k, ln] * wki
            for ln in range(nl):
                emf = xn[nmax, ln]
                d_in = dv[ln]
                if is_cur:
                    total = d_in + emf
                    lim_flag[ln] = abs(total) > imax
                    if lim_flag[ln]:
                        d_in = math.copysign(imax, total) - emf
                for i in range(n):
                    x[i, ln] = d_in * gamma[c, i] + xn[i, ln]
                theta = d_in * gth + xn[nmax + 1, ln]
                if fc > 0.0:  # Coulomb stick/slip (plant.coulomb_stick_slip): np.clip order
                    w0 = 0.0
                    for i in range(n):
                        w0 += x[i, ln] * rate_row[c, i]
                    tau = -w0 / g_tau
                    if tau < -fc:  # noqa: PLR1730
                        tau = -fc
                    if tau > fc:  # noqa: PLR1730
                        tau = fc
                    for i in range(n):
                        x[i, ln] += tau * gamma_tau[c, i]
                    theta += tau * gt_theta
                    tau_last[ln] = tau
                if theta > high or theta < low:
                    if theta > high:
                        limit, outward = high, 1.0
                    else:
                        limit, outward = low, -1.0
                    over = theta - limit
                    for i in range(n):
                        x[i, ln] -= over * pos_proj[c, i]
                    hr = 0.0
                    for i in range(n):
                        hr += x[i, ln] * rate_row[c, i]
                    if outward * hr > 0.0:
                        for i in range(n):
                            x[i, ln] -= hr * vel_proj[c, i]
        for ln in range(nl):
            r = r0 + ln
            state[r, 0] = rate[ln]
            state[r, 1] = tip_rate[ln]
            state[r, 2] = p_th[ln]
            state[r, 3] = p_y[ln]
            state[r, 4] = thermal[ln]
            bad_count[r] = n_bad[ln]
            limited[r] = lim_flag[ln]
            friction[r] = tau_last[ln]


@dataclass
class EpisodeCase:
    """One batch of arms for :func:`simulate_cases`: the objects the numpy loop would step.

    Attributes
    ----------
    plant : Plant
    controller : TipFeedbackController
    amplifier : Amplifier
        Same batch size ``B`` and period; the plant's drive matches the amplifier's mode.
    setpoint_rad : float or ndarray, shape (B,)
        theta_des [rad].
    initial_hub_angle_rad : float or ndarray, shape (B,)
        Hub angle at t = 0 [rad].
    command_delay_ticks : int
        Extra ticks of command delay (``simulate_episode(command_delay_ticks=...)``).
    """

    plant: Plant
    controller: TipFeedbackController
    amplifier: Amplifier
    setpoint_rad: float | FloatArray
    initial_hub_angle_rad: float | FloatArray = 0.0
    command_delay_ticks: int = 0


def set_threads(n: int | None) -> int:
    """Use ``n`` threads for the kernel's rows (None: all numba may use); returns the number."""
    most = int(getattr(numba.config, "NUMBA_NUM_THREADS"))  # noqa: B009 (set at import)
    m = most if n is None else int(n)
    if not 1 <= m <= most:
        raise ValueError(f"threads must be in [1, {most}], got {n!r}")
    numba.set_num_threads(m)
    return m


def simulate_episode_kernel(
    plant: Plant,
    controller: TipFeedbackController,
    amplifier: Amplifier,
    setpoint_rad: float | FloatArray,
    duration_s: float,
    *,
    initial_hub_angle_rad: float | FloatArray = 0.0,
    zero_delay: bool = False,
    command_delay_ticks: int = 0,
    fields: Iterable[str] | None = None,
) -> EpisodeRecord:
    """:func:`flexlink_control.episode.simulate_episode` on the compiled kernel (same arguments).

    Returns
    -------
    EpisodeRecord
        Per-tick arrays of shape (T, B) (transposed views of the kernel's row-major output).
    """
    case = EpisodeCase(
        plant, controller, amplifier, setpoint_rad, initial_hub_angle_rad, command_delay_ticks
    )
    return simulate_cases([case], duration_s, zero_delay=zero_delay, fields=fields)[0]


def simulate_cases(
    cases: Sequence[EpisodeCase],
    duration_s: float,
    *,
    zero_delay: bool = False,
    fields: Iterable[str] | None = None,
) -> list[EpisodeRecord]:
    """Run one episode per row of every case in one compiled loop.

    Parameters
    ----------
    cases : sequence of EpisodeCase
        Batches of arms; each may have its own model (AMM/FEM, any state count), amplifier,
        gains, setpoint and delay. All share the tick period and ``duration_s``.
    duration_s : float
        Episode length [s]; ``T = round(duration_s / dt)``.
    zero_delay : bool
        As in ``simulate_episode``.
    fields : iterable of str, optional
        Fields to record (``flexlink_control.episode.RECORD_FIELDS``; None: all).

    Returns
    -------
    list of EpisodeRecord
        One per case, as ``simulate_episode`` returns it for that case.
    """
    if not cases:
        return []
    want = resolve_fields(fields)
    dt = cases[0].plant.dt_s
    preps = []
    for cs in cases:
        if not isinstance(cs.controller, TipFeedbackController):
            raise ControlError(
                f"the kernel runs the tip-feedback law (eq. 4.1) only, got "
                f"{type(cs.controller).__name__}; use flexlink_control.episode.simulate_episode"
            )
        if abs(cs.plant.dt_s - dt) > 1e-12:
            raise ControlError(f"cases need one tick period, got {dt} and {cs.plant.dt_s} s")
        preps.append(
            prepare_episode(
                cs.plant,
                cs.controller,
                cs.amplifier,
                cs.setpoint_rad,
                duration_s,
                initial_hub_angle_rad=cs.initial_hub_angle_rad,
                zero_delay=zero_delay,
                command_delay_ticks=cs.command_delay_ticks,
            )
        )
    T = preps[0][2]
    sizes = [cs.plant.batch for cs in cases]
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    R = int(starts[-1])
    C = len(cases)
    nmax = max(cs.plant.n_states for cs in cases)
    cst = np.zeros((C, _NC))
    # per case x @ W = [Phi x (padded to nmax) | back-EMF current | theta of Phi x]
    w_all = np.zeros((C, nmax, nmax + 2))
    vecs = {k: np.zeros((C, nmax)) for k in ("gamma", "gtau", "pos", "vel", "rate")}
    sense_cols = np.zeros((C, nmax, 2))
    truth_cols = np.zeros((C, nmax, 5))
    n_st = np.zeros(C, dtype=np.int64)
    case_lag = np.zeros(C, dtype=np.int64)
    row_const = np.zeros((R, 4))
    x0 = np.zeros((R, nmax))
    state = np.zeros((R, 5))
    any_noise = False
    noisy: list[tuple[int, np.random.Generator]] = []
    for i, (cs, (x_init, sp, _T, lg)) in enumerate(zip(cases, preps, strict=True)):
        pc = cs.plant.step_constants()
        cc = cs.controller.step_constants()
        ac = cs.amplifier.step_constants()
        n = cs.plant.n_states
        n_st[i] = n
        w_all[i, :n, :n] = pc["phi_t"]
        w_all[i, :n, nmax] = pc["emf_col"]
        w_all[i, :n, nmax + 1] = pc["theta_col"]
        for key, name in (
            ("gamma", "gamma"),
            ("gtau", "gamma_tau"),
            ("pos", "pos_proj"),
            ("vel", "vel_proj"),
            ("rate", "rate_row"),
        ):
            vecs[key][i, :n] = pc[name]
        sense_cols[i, :n] = pc["sense_cols"]
        truth_cols[i, :n] = pc["truth_cols"]
        gen = cs.plant.noise_generator()
        cst[i] = _case_constants(pc, cc, ac, gen is not None)
        if gen is not None:
            any_noise = True
            noisy.append((i, gen))
        a, b = int(starts[i]), int(starts[i + 1])
        case_lag[i] = lg
        row_const[a:b, 0] = sp
        row_const[a:b, 1] = cc["neg_kp"]
        row_const[a:b, 2] = cc["kd"]
        row_const[a:b, 3] = cc["kf"]
        x0[a:b, :n] = x_init
        rate0, tip0, prev_th, prev_y = cs.controller.filter_state()
        state[a:b, 0], state[a:b, 1], state[a:b, 2], state[a:b, 3] = rate0, tip0, prev_th, prev_y
        state[a:b, 4] = cs.amplifier.thermal_a2
    noise = np.zeros((R, T) if any_noise else (1, 1))
    for i, gen in noisy:
        a, b = int(starts[i]), int(starts[i + 1])
        noise[a:b] = gen.standard_normal((T, b - a)).T
    want_float = np.array([k in want for k in _FLOAT_FIELDS])
    want_truth = bool(want_float[5:].any())
    want_flags = bool(want & {"limit_low", "limit_high"})
    want_theta = want_truth or want_flags
    n_f = len(_FLOAT_FIELDS)
    out_f = np.zeros((n_f, R, T) if want_float.any() else (n_f, 1, 1))
    want_counts = "encoder_counts" in want
    want_sat = "saturated" in want
    out_counts = np.zeros((R, T) if want_counts else (1, 1), dtype=np.int64)
    out_sat = np.zeros((R, T) if want_sat else (1, 1), dtype=np.bool_)
    out_theta = np.zeros((R, T) if want_theta else (1, 1))
    bad = np.zeros(R, dtype=np.int64)
    limited = np.zeros(R, dtype=np.bool_)
    friction = np.zeros(R)
    err = np.full(R, -1, dtype=np.int64)
    blocks = [
        (i, a, min(LANES, int(starts[i + 1]) - a))
        for i in range(C)
        for a in range(int(starts[i]), int(starts[i + 1]), LANES)
    ]
    block_case, block_start, block_len = (
        np.array(v, dtype=np.int64) for v in zip(*blocks, strict=True)
    )
    with _CALL_LOCK, np.errstate(all="ignore"):
        _kernel(
            T,
            block_case,
            block_start,
            block_len,
            case_lag,
            n_st,
            cst,
            w_all,
            vecs["gamma"],
            vecs["gtau"],
            vecs["pos"],
            vecs["vel"],
            vecs["rate"],
            sense_cols,
            truth_cols,
            row_const,
            x0,
            noise,
            want_float,
            want_counts,
            want_sat,
            want_theta,
            out_f,
            out_counts,
            out_sat,
            out_theta,
            state,
            bad,
            limited,
            friction,
            err,
        )
    if (err >= 0).any():
        r = int(np.flatnonzero(err >= 0)[0])
        raise ControlError(
            f"tip_deflection_m must be finite, got a non-finite reading at tick {int(err[r])} "
            f"of row {r}"
        )
    records = []
    for i, cs in enumerate(cases):
        a, b = int(starts[i]), int(starts[i + 1])
        rate0, tip0, prev_th, prev_y = cs.controller.filter_state()
        rate0[:], tip0[:], prev_th[:], prev_y[:] = state[a:b, :4].T
        cs.amplifier.thermal_a2[:] = state[a:b, 4]
        cs.amplifier.bad_command_count[:] += bad[a:b]
        cs.plant.compliance_limited[:] = limited[a:b] & bool(cs.plant.step_constants()["current"])
        if cs.plant.step_constants()["coulomb_nm"] > 0.0:
            cs.plant.friction_torque_nm[:] = friction[a:b]
        records.append(
            _record(cs.plant, preps[i][1], T, want, out_f, out_counts, out_sat, out_theta, a, b)
        )
    return records


def _case_constants(
    pc: dict[str, Any], cc: dict[str, Any], ac: dict[str, Any], noise: bool
) -> FloatArray:
    v = np.zeros(_NC)
    v[_GTH] = pc["gamma_theta"]
    v[_LOW], v[_HIGH] = pc["low_rad"], pc["high_rad"]
    v[_CUR], v[_IMAX] = float(pc["current"]), pc["imax_a"]
    v[_RES], v[_FLOOR] = pc["resolution_rad"], float(pc["floor"])
    v[_LSB], v[_HALF] = pc["adc_lsb_v"], pc["adc_half"]
    v[_VPS], v[_KDEFL], v[_NSTD] = (
        pc["volts_per_strain"],
        pc["deflection_per_strain"],
        pc["noise_std_v"],
    )
    v[_B0], v[_A1], v[_ULIM] = cc["b0"], cc["a1"], cc["output_limit_v"]
    v[_ACUR], v[_GI] = float(ac["current"]), ac["current_gain_a_v"]
    v[_PEAK], v[_CONT] = ac["peak_current_a"], ac["max_continuous_current_a"]
    v[_CONT2], v[_DECAY] = ac["continuous_a2"], ac["decay"]
    v[_GV], v[_VMAX] = ac["voltage_gain_v_v"], ac["max_voltage_v"]
    v[_NOISE] = float(noise)
    v[_FC], v[_GTAU], v[_GTAUTH] = pc["coulomb_nm"], pc["g_tau"], pc["gamma_tau_theta"]
    return v


def _record(  # noqa: PLR0917
    plant: Plant,
    sp: FloatArray,
    T: int,
    want: frozenset[str],
    out_f: FloatArray,
    out_counts: NDArray[np.int64],
    out_sat: NDArray[np.bool_],
    out_theta: FloatArray,
    a: int,
    b: int,
) -> EpisodeRecord:
    B = b - a
    empty = np.zeros((0, B))

    def fl(name: str) -> FloatArray:
        if name not in want:
            return empty
        return out_f[_FLOAT_FIELDS.index(name), a:b].T

    theta = out_theta[a:b].T if out_theta.shape[1] == T else np.zeros((0, B))
    return EpisodeRecord(
        time_s=np.arange(T, dtype=np.float64) * plant.dt_s,
        setpoint_rad=sp,
        length_m=plant.length_m,
        encoder_angle_rad=fl("encoder_angle_rad"),
        encoder_counts=out_counts[a:b].T
        if "encoder_counts" in want
        else np.zeros((0, B), np.int64),
        bridge_voltage_v=fl("bridge_voltage_v"),
        sg_tip_deflection_m=fl("sg_tip_deflection_m"),
        command_v=fl("command_v"),
        drive=fl("drive"),
        saturated=out_sat[a:b].T if "saturated" in want else np.zeros((0, B), np.bool_),
        hub_angle_rad=fl("hub_angle_rad"),
        hub_rate_rad_s=fl("hub_rate_rad_s"),
        tip_deflection_m=fl("tip_deflection_m"),
        tip_position_m=fl("tip_position_m"),
        armature_current_a=fl("armature_current_a"),
        limit_low=plant.at_low_limit(theta) if "limit_low" in want else np.zeros((0, B), bool),
        limit_high=plant.at_high_limit(theta) if "limit_high" in want else np.zeros((0, B), bool),
    )
