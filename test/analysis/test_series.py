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
from hypothesis import given, settings
from hypothesis import strategies as st

from tvsmc_ros.analysis.series import TopicNames, _exact, _pick, _reference_at, load_series
from tvsmc_ros.bag.columns import TrajectoryColumns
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


def _reference_by_definition(ref, t_ns, n):
    """Latest point at or before each instant, Taylor over dt > 0, NaN before the first."""
    q_d, qdot_d, qddot_d = (np.full((t_ns.size, n), np.nan) for _ in range(3))
    for i, t in enumerate(t_ns.tolist()):
        k = int(np.searchsorted(ref.stamp_ns, t, side="right")) - 1
        if k < 0:
            continue
        dt = (t - int(ref.stamp_ns[k])) / 1e9
        p, v, a = ref.positions[k], ref.velocities[k], ref.accelerations[k]
        a0 = np.where(np.isnan(a), 0.0, a)
        q_d[i] = p + (v * dt + 0.5 * a0 * dt * dt) if dt > 0 else p
        qdot_d[i] = v + a0 * dt if dt > 0 else v
        qddot_d[i] = a
    return q_d, qdot_d, qddot_d


@given(
    st.lists(st.integers(0, 60), min_size=1, max_size=40, unique=True),
    st.lists(st.integers(-5, 70), min_size=0, max_size=60),
    st.integers(0, 2**32),
)
@settings(max_examples=150, deadline=None)
def test_reference_at_matches_its_definition(points, samples, seed) -> None:
    rng = np.random.default_rng(seed)
    n, ms = 2, 1_000_000
    stamp = np.sort(np.asarray(points, dtype=np.int64)) * ms
    acc = rng.standard_normal((stamp.size, n))
    acc[rng.random(acc.shape) < 0.2] = np.nan  # points that left the acceleration empty
    ref = TrajectoryColumns(
        ("a", "b"),
        stamp,
        rng.standard_normal((stamp.size, n)),
        rng.standard_normal((stamp.size, n)),
        acc,
        stamp[:1],
    )
    t_ns = np.sort(np.asarray(samples, dtype=np.int64)) * ms + rng.integers(0, 3) * (ms // 2)
    got = _reference_at(ref, t_ns, n)
    for g, e in zip(got, _reference_by_definition(ref, t_ns, n), strict=True):
        assert g.shape == (t_ns.size, n) and g.flags.c_contiguous
        assert np.array_equal(g, e, equal_nan=True)


@given(st.lists(st.integers(0, 50), max_size=40, unique=True), st.integers(0, 2**32))
@settings(max_examples=100, deadline=None)
def test_exact_and_pick_take_the_rows_of_equal_stamps(stamps, seed) -> None:
    rng = np.random.default_rng(seed)
    have = np.sort(np.asarray(stamps, dtype=np.int64))
    at = np.sort(rng.choice(np.arange(-2, 53), size=rng.integers(0, 30), replace=False))
    for query in (at, have.copy()):  # any instants; the very same grid
        idx = _exact(have, query)
        assert np.array_equal(idx, [stamps_index(have, t) for t in query.tolist()])
        for order in ("C", "F"):
            values = np.asarray(rng.standard_normal((have.size, 2)), order=order)
            got = _pick(values, idx, 2)
            expect = np.array([values[i] if i >= 0 else (np.nan, np.nan) for i in idx.tolist()])
            assert got.flags.c_contiguous
            assert np.array_equal(got, expect.reshape(-1, 2), equal_nan=True)


def stamps_index(have: np.ndarray, t: int) -> int:
    hit = np.flatnonzero(have == t)
    return int(hit[0]) if hit.size else -1
