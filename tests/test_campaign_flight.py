"""The campaign flight's speed paths change nothing of a flight: the bank's observers stop once a failure is
identified and handled only while nobody listens to their residuals, and the local cluster's workers run
without Dask's statistical profiler."""

from __future__ import annotations

import pytest

from onboard.bus import Bus
from onboard.msgs import to_dict
from onboard.sim.scenarios import FaultPlan, run_scenario


def _report(bus: Bus) -> dict:
    r = run_scenario("fault-hover", seed=3, duration_s=17.0, faults=[FaultPlan(rotor=2, at_t_s=15.0)], bus=bus)
    d = to_dict(r)
    d.pop("wall_s")
    d.pop("realtime_factor")
    return d


def test_a_flight_is_the_same_whether_or_not_anyone_listens_to_the_fdi_residuals():
    statuses = []
    heard = Bus()
    heard.subscribe("fdi/status", lambda topic, msg: statuses.append(msg))
    with_listener, alone = _report(heard), _report(Bus())
    assert alone["fdi"]["identified_rotor"] == 2 and alone["fdi"]["reconfigured_t_s"] is not None
    assert with_listener == alone
    # the listener still hears the residuals after the identification, every FDI period to the end
    handled_t = alone["fdi"]["reconfigured_t_s"]
    after = [s for s in statuses if s.t_s > handled_t]
    assert after and after[-1].t_s > 16.9 and all(s.handled_rotor == 2 for s in after)
    assert len({s.residuals for s in after}) > 100  # the observers kept running for it


@pytest.mark.slow  # about 7 s on the shared machine: a local cluster of one worker starting
def test_the_local_cluster_runs_without_the_profiler_and_with_slow_ticks():
    import dask

    from ftground.campaign import engine

    client = engine.connect(1)
    try:
        keys = sorted(engine.WORKER_CONFIG)
        seen = client.run(lambda: [dask.config.get(k) for k in keys])
        assert list(seen.values()) == [[engine.WORKER_CONFIG[k] for k in keys]]
        assert seen and engine.WORKER_CONFIG["distributed.worker.profile.enabled"] is False
        # the scheduler (in this process) was made under the same settings: its loop ticks every second
        assert client.run_on_scheduler(lambda dask_scheduler: dask_scheduler._tick_interval) == 1.0
    finally:
        client.close()
        client.cluster.close()
    assert dask.config.get("distributed.worker.profile.enabled") is True  # the calling process keeps its own
