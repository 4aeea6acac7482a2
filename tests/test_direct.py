"""Direct calls of compiled kernels (engine/direct.py): the machine code numba compiled for
the argument types of a key, called without the per-call dispatch, must give what the
dispatcher gives for every type the key tells apart."""

import numpy as np
from numba import njit

from vibroimpact.engine.direct import DirectCalls, fingerprint


@njit(cache=False)
def weighted_sum(values, weights, scale):
    total = 0.0
    for i in range(values.shape[0]):
        total += values[i] * weights[i]
    return total * scale


def naive(values, weights, scale):
    return float(sum(float(v) * float(w) for v, w in zip(values, weights)) * scale)


def test_each_argument_type_gets_its_own_machine_code():
    calls = DirectCalls(weighted_sum)
    base = np.arange(1.0, 9.0)
    cases = [
        (base, np.full(8, 0.5), 2.0),
        (base[::2], np.full(4, 0.5), 2.0),                    # non-contiguous: layout A
        (np.arange(8), np.full(8, 0.25), 3),                  # int64 values, int scale
        (base.astype(np.float32), np.ones(8), 1.5),
    ]
    read_only = base.copy()
    read_only.flags.writeable = False
    cases.append((read_only, np.full(8, 2.0), -1.0))
    for repeat in range(2):                      # the second round runs the direct entries
        for args in cases:
            got = calls.call(fingerprint(args), *args)
            assert got == naive(*args), (repeat, args)
    assert len(calls._entries) == len(cases)
    assert all(entry is not weighted_sum for entry in calls._entries.values())
    assert len(weighted_sum.signatures) == len(cases)


def test_fingerprints_tell_apart_what_numba_types_apart():
    a = np.zeros(4)
    frozen = a.copy()
    frozen.flags.writeable = False
    distinct = [a, a[::2], a.reshape(2, 2), a.astype(np.float32), frozen, 1.0, 1, True,
                (a, 1.0), (a, 1)]
    prints = [fingerprint(x) for x in distinct]
    assert len(set(prints)) == len(prints)
    assert fingerprint(np.ones(7)) == fingerprint(a)      # sizes and values are not types
