"""The scalar kernel's entry points: a small batch with traces runs on the calling thread
(nothing more to compile on a first run), a large one on threads; both give the same numbers
and share one compiled ``run_one`` (issue 21, item 6: what a cold start compiles)."""

from __future__ import annotations

import numpy as np

from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.plant import condition
from gpcpid.plant.perturb import perturb
from gpcpid.sim import kernel
from gpcpid.sim.signals import Disturbances
from gpcpid.sim.simulate import simulate

Ts = 0.01
CTL = {"fin": DiscretePid(PidGains(kp=2.0, ki=0.2, kd=1.5, tf=0.01), Ts),
       "thruster": DiscretePid(PidGains(kp=1.0, ki=0.05, kd=0.8, tf=0.01), Ts)}


def _batch():
    p = condition("middle")
    plants = [p, perturb(p, A1=0.8), perturb(p, A2=1.2)]
    return simulate(plants, CTL, duration=8.0, noise_var=[0.0, 0.01, 0.04], seed=[1, 2, 3],
                    disturbances=Disturbances(fin=0.5, fin_start=2.0))


def test_serial_and_threaded_batches_agree_bit_for_bit(monkeypatch):
    called = []
    f = kernel.run_batch
    monkeypatch.setattr(kernel, "run_batch", lambda *a: (called.append(1), f(*a))[1])
    small = _batch()
    assert called == []  # 3 x 801 run-steps: run_one per run on the calling thread
    monkeypatch.setattr(kernel, "SERIAL_RUN_STEPS", 0)
    threaded = _batch()
    assert called == [1]
    np.testing.assert_array_equal(small.traces, threaded.traces)
    for k, v in small.metrics.columns().items():
        np.testing.assert_array_equal(v, threaded.metrics.columns()[k], err_msg=k)
    # one compiled loop body for both paths (prange's index cast to int64): no signature with
    # another index type (other tests of the session may add signatures for other batches)
    assert all(str(sig[0]) == "int64" for sig in kernel.run_one.signatures), \
        kernel.run_one.signatures


def test_expm_stack_serial_and_parallel_agree_with_scipy():
    from scipy.linalg import expm

    from gpcpid.sim import expm as ex

    rng = np.random.default_rng(0)
    M = rng.normal(size=(300, 5, 5)) * 0.5
    par = ex.expm_batch(M)  # the parallel function (stacks of SERIAL_STACK or more)
    ser = ex.expm_serial(M)
    np.testing.assert_array_equal(par, ser)
    np.testing.assert_array_equal(ex.expm_stack(M), ser)
    for i in (0, 7, M.shape[0] - 1):
        np.testing.assert_allclose(ser[i], expm(M[i]), rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(ex.expm_stack(M[:20]), ser[:20])
