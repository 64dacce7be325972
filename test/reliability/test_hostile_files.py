"""``tvsmc analyze``, ``tvsmc play`` and ``tvsmc recover`` on hostile files, as subprocesses.

Every input gets: a bounded run (a hang is a failure), no Python traceback, and either a
clear one-line error with a non-zero exit, or (only where the input still holds a usable bag)
a correct result. Existing output is never written over. The good bags come from the
project's own BagWriter and from rosbags; the hostile ones are cut, bit-flipped, emptied,
replaced or mislabelled copies (see :func:`probes.hostile_bags`).
"""

from __future__ import annotations

import json
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from .probes import hostile_bags, one_line_failure, sentinel_dir, snapshot, tvsmc

#: inputs nothing can be read from: every tool fails with one line
UNREADABLE = [
    "empty_mcap",
    "empty_file",
    "not_mcap",
    "sqlite3_like",
    "missing_path",
    "dir_without_mcap",
]
#: data lost or corrupted inside the data section: analyze and play refuse, recover salvages
DAMAGED = [
    "truncated_5pct",
    "truncated_60pct",
    "truncated_last_byte",
    "truncated_rosbags_50pct",
    "bitflip_2pct",
    "bitflip_40pct",
]
#: flips outside any CRC-checked byte (summary indexes, rosbags' CRC-less chunks): the tool
#: may refuse, or must give exactly the good bag's result (never a silently different one)
SILENT_FLIPS = ["bitflip_97pct", "bitflip_rosbags_40pct"]
WRONG_SCHEMA = ["wrong_schema_string", "wrong_schema_lying"]
BAD_METADATA = ["broken_metadata_yaml", "metadata_not_a_mapping"]
ALL = UNREADABLE + DAMAGED + SILENT_FLIPS + WRONG_SCHEMA + BAD_METADATA

Results = dict[tuple[str, str], subprocess.CompletedProcess[str]]


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return hostile_bags(tmp_path_factory.mktemp("hostile"))


@pytest.fixture(scope="module")
def before(bags: dict[str, Path]) -> dict[str, dict[str, bytes]]:
    return {name: snapshot(p) for name, p in bags.items()}


@pytest.fixture(scope="module")
def results(
    bags: dict[str, Path],
    before: dict[str, dict[str, bytes]],
    ros_env: dict[str, str],
    tmp_path_factory: pytest.TempPathFactory,
) -> Results:
    """Every (tool, input) run once, two at a time (2-core machine), each under a timeout."""
    outs = tmp_path_factory.mktemp("outs")
    env = {**ros_env, "MPLBACKEND": "Agg"}
    jobs: dict[tuple[str, str], list[str]] = {}
    for name in [*ALL, "good", "rosbags_good"]:
        path = bags[name] if name in bags else bags["truncated_5pct"].parent / name
        jobs[("analyze", name)] = ["analyze", "--json", str(path)]
        jobs[("play", name)] = ["play", str(path), "--rate", "50"]
        jobs[("recover", name)] = ["recover", str(path), "--out", str(outs / name)]
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {key: pool.submit(tvsmc, args, env, 60.0) for key, args in jobs.items()}
        return {key: f.result() for key, f in futures.items()}


def _good_json(results: Results) -> dict:
    res = results[("analyze", "good")]
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def test_good_bags_work_with_every_tool(results: Results, tmp_path_factory) -> None:
    """The baseline: without it every refusal below would prove nothing."""
    for name in ("good", "rosbags_good"):
        for tool in ("analyze", "play", "recover"):
            res = results[(tool, name)]
            assert res.returncode == 0, (tool, name, res.stderr)
            assert "Traceback" not in res.stderr
    assert _good_json(results)["bags"][0]["metrics"]["iae"]


@pytest.mark.parametrize("name", ALL)
def test_analyze_refuses_with_one_line(results: Results, name: str) -> None:
    res = results[("analyze", name)]
    if name in SILENT_FLIPS and res.returncode == 0:
        doc = json.loads(res.stdout)
        good = _good_json(results)
        assert doc["bags"][0]["metrics"] == good["bags"][0]["metrics"], "silently different"
        return
    line = one_line_failure(res)
    assert res.returncode == 1
    assert line.startswith("tvsmc analyze: error: "), line
    assert res.stdout == "", "partial output on stdout"


@pytest.mark.parametrize("name", UNREADABLE + DAMAGED + ["wrong_schema_lying"])
def test_play_refuses_before_publishing(results: Results, name: str) -> None:
    """A bag whose bytes are corrupt (CRC, truncation) or do not decode as the declared
    schema must not be republished: play reads the whole bag first and refuses it."""
    res = results[("play", name)]
    line = one_line_failure(res)
    assert res.returncode == 1
    assert line.startswith("tvsmc play: error: "), line
    assert "playing" not in res.stdout


@pytest.mark.parametrize("name", SILENT_FLIPS + BAD_METADATA)
def test_play_on_index_damage_is_clean(results: Results, name: str) -> None:
    res = results[("play", name)]
    assert "Traceback" not in res.stderr, res.stderr
    if res.returncode != 0:
        one_line_failure(res)
    else:
        assert res.stdout.splitlines()[-1].startswith("played "), res.stdout


@pytest.mark.parametrize("name", UNREADABLE)
def test_recover_refuses_unreadable_with_one_line(
    results: Results, bags: dict[str, Path], name: str
) -> None:
    res = results[("recover", name)]
    line = one_line_failure(res)
    assert res.returncode == 1 and line.startswith("tvsmc recover: error: "), line
    out = bags["truncated_5pct"].parent.parent.glob("outs*/" + name)
    assert not list(out), "an output bag was left behind"


@pytest.mark.parametrize("name", DAMAGED + SILENT_FLIPS + WRONG_SCHEMA + BAD_METADATA)
def test_recover_salvages_a_readable_prefix_or_refuses(
    results: Results, bags: dict[str, Path], name: str, tmp_path_factory
) -> None:
    res = results[("recover", name)]
    assert "Traceback" not in res.stderr, res.stderr
    if res.returncode != 0:
        one_line_failure(res)
        return
    warnings = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(warnings) <= 1, res.stderr
    out = Path(res.stdout.split(" into ")[1].split(":")[0])
    with AnyReader([out]) as reader:  # an independent reader opens what recover wrote
        counts = {c.topic: c.msgcount for c in reader.connections}
        n_read = sum(1 for _ in reader.messages())
    assert n_read == sum(counts.values()) > 0
    good = 400 * 3 + 400 + 40  # states, commands, diagnostics, clock, reference windows
    assert n_read <= good


@pytest.mark.parametrize("name", [*UNREADABLE, *DAMAGED, *WRONG_SCHEMA, *BAD_METADATA])
def test_inputs_are_never_modified(
    results: Results, bags: dict[str, Path], before: dict[str, dict[str, bytes]], name: str
) -> None:
    assert all(results[(t, name)] for t in ("analyze", "play", "recover"))
    assert snapshot(bags[name]) == before[name]


@pytest.mark.parametrize("name", ["good", "truncated_60pct", "bitflip_40pct", "not_mcap"])
def test_recover_never_writes_over_an_existing_output(
    bags: dict[str, Path], ros_env: dict[str, str], tmp_path: Path, name: str
) -> None:
    src = bags[name] if name in bags else bags["truncated_5pct"].parent / name
    out = tmp_path / "existing"
    expected = sentinel_dir(out)
    res = tvsmc(["recover", str(src), "--out", str(out)], ros_env, timeout=60)
    one_line_failure(res)
    assert snapshot(out) == expected


@pytest.mark.parametrize("name", ["truncated_60pct", "bitflip_2pct", "wrong_schema_lying"])
def test_recover_in_place_failure_or_success_is_atomic(
    bags: dict[str, Path], ros_env: dict[str, str], tmp_path: Path, name: str
) -> None:
    """In place: either the rebuilt bag replaces the old one whole, or nothing changes."""
    import shutil

    bag = tmp_path / name
    shutil.copytree(bags[name], bag)
    old = snapshot(bag)
    res = tvsmc(["recover", str(bag)], ros_env, timeout=60)
    assert "Traceback" not in res.stderr, res.stderr
    if res.returncode != 0:
        one_line_failure(res)
        assert snapshot(bag) == old
    else:
        with AnyReader([bag]) as reader:
            assert sum(1 for _ in reader.messages()) > 0
    assert [p.name for p in tmp_path.iterdir()] == [name], "staging directories left behind"


@pytest.mark.parametrize("name", ["truncated_60pct", "wrong_schema_string", "missing_path"])
def test_analyze_plots_never_touch_existing_output_on_failure(
    bags: dict[str, Path], ros_env: dict[str, str], tmp_path: Path, name: str
) -> None:
    plots = tmp_path / "plots"
    expected = sentinel_dir(plots)
    good = bags["truncated_5pct"].parent / "good"
    # the good bag first: a failure on the second bag must not leave the first one's plots
    res = tvsmc(
        ["analyze", str(good), str(bags[name]), "--plots", str(plots)],
        {**ros_env, "MPLBACKEND": "Agg"},
        timeout=60,
    )
    one_line_failure(res)
    assert snapshot(plots) == expected
