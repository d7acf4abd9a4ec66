"""The plant a recording was made on: command delay, motor lag and efficiency from the
commands and the poses (``formctl identify``).

For robot i and control tick k the recording holds the pose p_k = (x, y, ψ) at t_k and the
command u_k = (v, ω) the controller sent at t_k. The body velocity over tick k is measured from
two successive poses, exactly for the arc of model (1) with the velocities held:

    ω̂_k = wrap(ψ_{k+1} − ψ_k)/dt,   v̂_k = chord_k / (dt · sinc(ω̂_k dt/2)),

chord_k the displacement along the mid-tick heading. The plant of `formctl.plant` predicts it,
per channel c ∈ {v, ω},

    ŷ_k = K_c · z_k(τ_c, d) − m_k,

z_k the mean over tick k of the command delayed by d whole ticks (zero before the first
arrives) through the first-order lag τ_c from rest, exactly (zero-order hold):
w_{k+1} = a·w_k + (1 − a)·c_k, z_k = (1 − β)·c_k + β·w_k, a = e^{−dt/τ}, β = (τ/dt)(1 − a),
c_k = u_{k−d}. K_c is the channel's efficiency; m_k the recording's disturbance where it is
known (a simulated run), else an unknown constant (a bias b_c = −m̄_c fitted beside K_c).

The fit: for every τ on a grid and every d the pair (K_c, b_c) is linear least squares; d
minimises the channels' summed 1 − R²; τ_c is refined between its grid neighbours. Each
estimate's 95 % interval comes from a moving-block bootstrap over ticks (blocks of 1 s, the
same blocks for every robot and channel). A parameter the recording does not excite —
a channel whose command is nearly constant, a delay or lag whose change moves the prediction
by less than `EXCITATION` of the signal (the lag: in either channel) — is refused with the
reason (`NotExcitedError`).

Modules: `recording` (the data), `prediction` (delay, lag, smoothing), `channel` (one channel's
least squares and its bootstrap sums), `fit` (`identify`), `estimates` (what it finds),
`replay` (`check`), `fragment` (the ``plant:`` YAML and ``--set`` arguments), `wheels` (the
wheel channels of ``--wheels``), `sent` (a drive's sent wheels, ``link.csv``), `noise` (wheel
noise and lateral slip from what the fit leaves), `external` (a recording made elsewhere, read
by evaluate's readers, its commands held over each tick). scipy and the compiled kernels load
when a fit or a replay runs: reading a recording loads numpy alone, so that a hostile file is
refused within the readers' bounds.
"""

from formctl.identify.channel import TAU_GRID
from formctl.identify.estimates import ChannelFit, Estimate, Identified
from formctl.identify.external import read_external
from formctl.identify.fit import EXCITATION, MIN_COMMAND, NotExcitedError, identify
from formctl.identify.fragment import FRAGMENT, fragment, set_args, write_fragment
from formctl.identify.prediction import delayed, lagged, smoothed
from formctl.identify.recording import CHANNELS, Recording, read_run
from formctl.identify.replay import CheckResult, check, pose_error, replay
from formctl.identify.wheels import WHEELS, to_body, to_wheels

__all__ = [
    "CHANNELS",
    "WHEELS",
    "EXCITATION",
    "FRAGMENT",
    "MIN_COMMAND",
    "TAU_GRID",
    "ChannelFit",
    "CheckResult",
    "Estimate",
    "Identified",
    "NotExcitedError",
    "Recording",
    "check",
    "delayed",
    "fragment",
    "identify",
    "lagged",
    "pose_error",
    "read_external",
    "read_run",
    "replay",
    "set_args",
    "smoothed",
    "to_body",
    "to_wheels",
    "write_fragment",
]
