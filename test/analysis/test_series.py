"""Series alignment on sample stamps from bags written by rosbags (tvsmc_ros.analysis.series)."""

from __future__ import annotations

import numpy as np
import pytest
from bag_factory import (
    experiment_messages,
    make_experiment,
    write_mcap_ros2_file,
    write_rosbags_bag,
)

from tvsmc_ros.analysis.series import TopicNames, load_series
from tvsmc_ros.bag.reader import BagError, open_bag


@pytest.fixture(scope="module")
def exp():
    return make_experiment(n=2, steps=150, t0_ns=2_000_000_000)


def test_full_bag_series_matches_ground_truth(exp, tmp_path) -> None:
    bag = write_rosbags_bag(tmp_path / "b", experiment_messages(exp))
    s = load_series(bag)
    assert np.array_equal(s.t_ns, exp.t_ns)
    assert s.joints == exp.names
    assert np.array_equal(s.q, exp.q) and np.array_equal(s.qdot, exp.qdot)
    assert np.array_equal(s.q_d, exp.q_d)  # windows cover every sample: exact points
    assert np.array_equal(s.qddot_d, exp.qddot_d)
    assert np.array_equal(s.e1, exp.diag["e1"])
    assert np.array_equal(s.tau, exp.diag["tau_cmd"])
    assert s.controller == "atvsmc"
    assert s.t0 == pytest.approx(2.0)
    assert s.scalar("tau_max") == 50.0
    est = s.estimates()
    assert set(est) == {"delta", "d0", "d1", "d2"}
    assert est["d2"] == pytest.approx((0.3 * 0.149,) * 2)


def test_reference_taylor_from_latest_earlier_point(exp, tmp_path) -> None:
    msgs = experiment_messages(exp, reference_every=10, window=4)
    bag = write_mcap_ros2_file(tmp_path / "t.mcap", msgs)
    s = load_series(bag)
    k = 17  # window at sample 10 covers 10..13; sample 17 steps 4 ms from point 13
    dt = (exp.t_ns[k] - exp.t_ns[13]) / 1e9
    p, v, a = exp.q_d[13], exp.qdot_d[13], exp.qddot_d[13]
    assert np.allclose(s.q_d[k], p + v * dt + 0.5 * a * dt * dt, rtol=0, atol=1e-15)
    assert np.allclose(s.qdot_d[k], v + a * dt, rtol=0, atol=1e-15)
    assert np.array_equal(s.q_d[12], exp.q_d[12])
    assert not np.array_equal(s.q_d[k], exp.q_d[k])


def test_bag_without_diagnostics_uses_commands(exp, tmp_path) -> None:
    bag = write_rosbags_bag(tmp_path / "c", experiment_messages(exp, diagnostics=False))
    s = load_series(bag)
    assert not s.has_diagnostics and s.controller is None
    assert np.array_equal(s.t_ns, exp.t_ns)
    assert np.allclose(s.e1, exp.q - exp.q_d, atol=1e-15)
    assert np.array_equal(s.tau, exp.diag["tau_cmd"])
    assert "commands" in s.tau_source


def test_bag_with_joint_states_only_shifts_effort(exp, tmp_path) -> None:
    msgs = experiment_messages(exp, diagnostics=False, commands=False)
    s = load_series(write_rosbags_bag(tmp_path / "j", msgs))
    # effort at k+1 is the torque applied over [t_k, t_k+1): the command of sample k
    assert np.array_equal(s.tau[:-1], exp.diag["tau_cmd"][:-1])
    assert np.array_equal(s.tau[-1], s.tau[-2])
    assert "effort" in s.tau_source


def test_custom_topic_names_and_missing_topics(exp, tmp_path) -> None:
    msgs = [
        (t.replace("/joint_states", "/arm/js"), *rest)
        for t, *rest in experiment_messages(exp, diagnostics=False, commands=False)
    ]
    bag = write_rosbags_bag(tmp_path / "r", msgs)
    with pytest.raises(BagError, match="no /tvsmc/diagnostics and no /joint_states"):
        load_series(bag)
    s = load_series(bag, TopicNames(joint_states="/arm/js"))
    assert np.array_equal(s.q, exp.q)


def test_gravity_form_from_metadata_custom_data(exp, tmp_path) -> None:
    from bag_factory import TS
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = tmp_path / "g"
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_custom_data("gravity_form", "printed")
    w.open()
    msgs = experiment_messages(exp)[:40]
    conns = {}
    for topic, typ, log, msg in msgs:
        if topic not in conns:
            conns[topic] = w.add_connection(topic, typ, typestore=TS)
        w.write(conns[topic], log, TS.serialize_cdr(msg, typ))
    w.close()
    assert load_series(path).labels == {"gravity": "printed"}


def test_an_open_bag_is_read_and_left_open(exp, tmp_path) -> None:
    path = write_rosbags_bag(tmp_path / "o", experiment_messages(exp))
    with open_bag(path) as bag:
        s = load_series(bag)
        again = load_series(bag)  # still open: the caller owns it
        assert bag.topics()
    by_path = load_series(path)
    assert s.source == by_path.source == str(path)
    for f in ("t_ns", "q", "e1", "tau"):
        assert np.array_equal(getattr(s, f), getattr(by_path, f))
        assert np.array_equal(getattr(again, f), getattr(by_path, f))
