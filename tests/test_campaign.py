"""A tiny campaign on a real Dask LocalCluster: report, failures, resume."""

import json
import os

import pytest

distributed = pytest.importorskip("distributed")

from tools import campaign  # noqa: E402

pytestmark = [pytest.mark.process, pytest.mark.mission]


def tiny_spec(name: str, seed0: int, draw_seed: int) -> str:
    """A four-run station_keep campaign: sonar failure mode and range noise drawn."""
    return f"""
[campaign]
name = "{name}"
mission = "station_keep"
scenario = "paper_tank"
runs = 4
seed0 = {seed0}
draw_seed = {draw_seed}
overrides = ["sonar.fail_at_s=20.0"]

[params."sonar.fail_mode"]
dist = "choice"
values = ["none", "silent"]

[params."sonar.range_noise_m"]
dist = "uniform"
low = 0.005
high = 0.02
"""


SPEC = tiny_spec("tiny", 10, 3)


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as lc:
        yield lc


def test_draws_reproducible(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(SPEC)
    c = campaign.load_spec(str(p))
    a, b = campaign.draw_runs(c), campaign.draw_runs(c)
    assert a == b and len(a) == 4
    assert [r["spec"]["seed"] for r in a] == [10, 11, 12, 13]
    assert all(0.005 <= r["drawn"]["sonar.range_noise_m"] <= 0.02 for r in a)


def test_campaign_resume_on_local_cluster(tmp_path, cluster):
    p = tmp_path / "tiny.toml"
    p.write_text(SPEC)
    c = campaign.load_spec(str(p))
    plan = campaign.draw_runs(c)
    silent = {r["id"] for r in plan if r["drawn"]["sonar.fail_mode"] == "silent"}
    assert 0 < len(silent) < 4, "draw_seed should give both kinds of run"
    out = tmp_path / "out"
    with distributed.Client(cluster) as client:
        # "interrupted": only two runs finish
        r1 = campaign.run_campaign(c, str(out), address=client, limit=2, quiet=True)
        assert r1["finished"] == 2 and r1["this_invocation"]["ran"] == 2
        assert r1["this_invocation"]["workers"] == 2
        res_dir = out / "tiny" / "results"
        first = {f: (res_dir / f).read_text() for f in os.listdir(res_dir)}
        assert len(first) == 2
        # resume: the two finished runs are not redone
        r2 = campaign.run_campaign(c, str(out), address=client, quiet=True)
    inv = r2["this_invocation"]
    assert inv["ran"] == 2 and inv["skipped_done"] == 2
    assert {f: (res_dir / f).read_text() for f in first} == first
    assert r2["finished"] == 4
    hosts_pids = {json.loads((res_dir / f).read_text())["run_dir"] for f in os.listdir(res_dir)}
    assert len(hosts_pids) == 4                      # every run in its own folder
    # silent sonar at 20 s -> failure; the others succeed
    assert {f["id"] for f in r2["failures"]} == silent
    assert r2["succeeded"] == 4 - len(silent)
    assert r2["success_rate"] == pytest.approx((4 - len(silent)) / 4)
    for f in r2["failures"]:
        assert "--set sonar.fail_mode=silent" in f["command"] and f"--seed {f['seed']}" in f["command"]
    assert r2["distributions"]["time_to_complete_s"]["n"] == 4 - len(silent)
    md = (out / "tiny" / "report.md").read_text()
    assert "success rate" in md and "reproduce:" in md
    assert (out / "tiny" / "hist_final_error_m.png").exists()
