"""What ``tune`` scores: RMS error on chosen samples of one or several logs, each filter run causally.

A *piece* is one log and a mask of its samples. The filter always runs over the whole log
(causally, as it would live); only the samples of the piece are scored. With one log, the
evaluation window is cut into contiguous blocks in time and the pieces alternate
(:func:`blocked_split`): the search fits the even blocks, the odd ones are held out. With several
logs, each log is a piece and the held-out score leaves one log out at a time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from tiltlog.filters import run_method
from tiltlog.log import Log
from tiltlog.metrics import evaluation_window
from tiltlog.paramset import Identified, ParamSet
from tiltlog.resolve import log_evidence, resolve_filter

__all__ = ["Piece", "blocked_split", "whole_log", "rms_on", "params_on", "BLOCKS"]

#: Number of contiguous blocks the evaluation window of a single tuning log is cut into.
BLOCKS = 8
_MIN_BLOCK_S = 4.0


@dataclass(frozen=True, eq=False)
class Piece:
    """Samples ``mask`` of log ``log`` (index into the list of logs a score runs over)."""

    log: int
    mask: np.ndarray


def whole_log(index: int, log: Log, skip_s: float) -> Piece:
    """The evaluation window of ``log`` as one piece."""
    w = evaluation_window(log.n_samples, log.sample_rate_hz, skip_s)
    m = np.zeros(log.n_samples, dtype=bool)
    m[w.slice] = True
    return Piece(index, m)


def blocked_split(index: int, log: Log, skip_s: float, blocks: int = BLOCKS) -> tuple[Piece, Piece]:
    """(fit, held-out): alternate contiguous blocks of the evaluation window of one log.

    ``blocks`` blocks of equal length (fewer when that would make them shorter than 4 s, at least
    two); even blocks fit, odd blocks are held out. Time blocks, not random samples: the errors of
    neighbouring samples are strongly correlated, a random split would hold out nothing.
    """
    w = evaluation_window(log.n_samples, log.sample_rate_hz, skip_s)
    n = w.stop - w.start
    k = int(max(2, min(blocks, n / (_MIN_BLOCK_S * log.sample_rate_hz))))
    edges = w.start + np.round(np.linspace(0, n, k + 1)).astype(int)
    fit = np.zeros(log.n_samples, dtype=bool)
    held = np.zeros(log.n_samples, dtype=bool)
    for i in range(k):
        (fit if i % 2 == 0 else held)[edges[i]:edges[i + 1]] = True
    return Piece(index, fit), Piece(index, held)


def params_on(method: str, log: Log, table: Mapping[str, float], identified: Identified):
    """The per-sample parameters a rate-free ``table`` gives on ``log``: the one resolution
    (:func:`tiltlog.resolve.resolve_filter`) of a file of ``identified`` and ``table``, as it is (``choose=False``:
    what is scored is the table itself)."""
    ps = ParamSet(identified=identified, methods={method: table})
    return resolve_filter(method, log_evidence(log, ps, identify=False), ps, choose=False).params


def errors_on(method: str, log: Log, table: Mapping[str, float], identified: Identified) -> np.ndarray:
    """Estimate minus encoder over the whole log, the filter run causally from the first sample."""
    est = run_method(method, log, params_on(method, log, table, identified), identified.sensor)
    return est.theta_deg - log.encoder_deg


def rms_on(err: np.ndarray, piece: Piece) -> float:
    """RMS of ``err`` over ``piece`` (1e9 when not finite, so a search steps away)."""
    e = err[piece.mask]
    e = e[np.isfinite(e)]
    if e.size == 0:
        return 1e9
    r = float(np.sqrt(np.mean(e * e)))
    return r if math.isfinite(r) else 1e9


def mean_rms(method: str, logs: Sequence[Log], pieces: Sequence[Piece], table: Mapping[str, float],
             identified: Identified) -> float:
    """Mean over ``pieces`` of their RMS error, each log's filter run once."""
    errs = {}
    out = []
    for p in pieces:
        if p.log not in errs:
            errs[p.log] = errors_on(method, logs[p.log], table, identified)
        out.append(rms_on(errs[p.log], p))
    return float(np.mean(out))
