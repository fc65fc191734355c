"""The Dask engine on a real LocalCluster (2 worker processes on loopback): the same bits
as the serial engine, the dashboard printed, a worker killed mid-run, an unreachable
scheduler."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

import ctrqp.batch as cb
from ctrqp.batch.dask_engine import DaskEngine
from ctrqp.batch.inputs import SEGMENT
from ctrqp.batch.status import OK
from ctrqp.errors import SchedulerError

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address="127.0.0.1:0")
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def test_local_cluster_gives_the_serial_bits_and_prints_the_dashboard(robot, client, capsys):
    rows = cb.Samples(robot, 6 * SEGMENT + 5, seed=2)
    q = ("tip", "J", "vmi")
    ref = cb.evaluate(robot, rows, quantities=q, engine="serial", progress=False)
    out = cb.evaluate(robot, rows, quantities=q, engine=client, progress=True, chunk=SEGMENT)
    _same(ref, out)
    assert "Dask dashboard at http://127.0.0.1:" in capsys.readouterr().err


def test_a_worker_killed_mid_run_loses_and_duplicates_nothing(robot, client):
    rows = cb.Samples(robot, 12 * SEGMENT, seed=4)
    ref = cb.evaluate(robot, rows, engine="serial", progress=False)
    pids = list(client.run(os.getpid).values())
    killed = []

    def kill(done, total):
        if not killed:
            killed.append(pids[0])
            os.kill(pids[0], signal.SIGKILL)

    out = cb.evaluate(robot, rows, engine=client, progress=kill, chunk=SEGMENT)
    assert killed
    _same(ref, out)
    assert np.all(out["status"] == OK)
    deadline = time.monotonic() + 60
    while len(client.scheduler_info()["workers"]) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)  # the nanny restarts the worker for the next test


def test_an_unreachable_scheduler_is_a_named_error_not_a_hang():
    with pytest.raises(SchedulerError, match="cannot reach the Dask scheduler"):
        DaskEngine(address="tcp://127.0.0.1:9")  # refused within CONNECT_TIMEOUT
