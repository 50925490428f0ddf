"""Central finite differences of a vector function with the step chosen by a sweep."""

import numpy as np

H_SWEEP = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5)  # relative to max(1, |p|)
NEWTON_TOL = 1e-12  # the Newton tolerance of solves at rtol = 1e-9


def central_differences(f, p0, sweep=H_SWEEP):
    """Derivatives (n_out, n_par) of f at p0 and the steps used.

    Per parameter, the step is the one of the sweep at which two consecutive estimates
    agree best (truncation error falls with h, round-off grows as 1/h), measured on the
    outputs whose derivative is above the resolution of the differences (so that a
    derivative that is zero up to noise does not pull the step up)."""
    p0 = np.asarray(p0, dtype=float)
    out0 = np.abs(np.asarray(f(p0)))
    D, H = [], []
    for j in range(p0.size):
        scale = max(1.0, abs(p0[j]))
        ests = []
        for h in sweep:
            e = np.zeros(p0.size)
            e[j] = h * scale
            ests.append((np.asarray(f(p0 + e)) - np.asarray(f(p0 - e))) / (2 * h * scale))
        ests = np.array(ests)
        noise = 10 * NEWTON_TOL * (1.0 + out0)[None, :] / (np.asarray(sweep)[1:, None] * scale)
        change = np.max(np.abs(np.diff(ests, axis=0)) / (np.abs(ests[1:]) + noise), axis=1)
        k = int(np.argmin(change)) + 1
        D.append(ests[k])
        H.append(sweep[k] * scale)
    return np.array(D).T, np.array(H)


def agrees(J, fd, H, out0, rtol=1e-5):
    """|J - fd| <= rtol |fd| + the resolution of a difference of two Newton solutions
    converged to NEWTON_TOL (|error| <= NEWTON_TOL (1 + |out|) each, over 2 h).

    Returns (mask of agreeing entries, relative errors)."""
    J, fd = np.asarray(J), np.asarray(fd)
    noise = 10 * NEWTON_TOL * (1.0 + np.abs(np.asarray(out0)))[:, None] / np.asarray(H)[None, :]
    err = np.abs(J - fd)
    return err <= rtol * np.abs(fd) + noise, err / np.maximum(np.abs(fd), 1e-300)
