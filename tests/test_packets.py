"""Per-packet flow records: packets.parquet agrees with the summary and with the hand-over log,
hops.parquet with --trace-hops, and the report's Packets section from them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import desim
from desim.cli import main
from desim.record.results import write_run


@pytest.fixture(scope="module")
def done_run():
    """Env 1.2 with MB-2, seed 0: completes (1,000 data packets and their acknowledgements)."""
    return desim.run("scenarios/designed/env-1.2.yaml", "mb2", 0, trace_hops=True)


def test_packets_agree_with_the_summary(done_run) -> None:
    pk, s = done_run.traces["packets"], done_run.summary
    data, acks = pk[pk["kind"] == "data"], pk[pk["kind"] == "ack"]
    assert len(data) == s["p"] and data["delivered"].notna().sum() == s["p_s"]
    assert acks["delivered"].notna().sum() == s["acks_delivered"] == len(acks)
    assert list(pk["id"]) == list(range(len(pk)))
    # Each acknowledgement is created where and when its data packet arrived.
    assert (data["delivered"] <= data["acknowledged"]).all()
    assert sorted(data["acknowledged"].dropna()) == sorted(acks["delivered"].dropna())
    assert sorted(acks["created"]) == sorted(data["delivered"].dropna())
    assert (data["origin"] == "source").all() and (data["destination"] == "sink").all()
    assert (acks["origin"] == "sink").all()
    # A hand-over is a sent transmission that its next hop took.
    assert (pk["attempts"] - pk["failures"] == pk["hops"]).all()
    assert pk["held_by"].isna().all()        # everything delivered: nobody holds a packet
    assert done_run.summary["T_s"] == int(pk["delivered"].max()) + 1


def test_hop_log_matches_the_hop_counts(done_run) -> None:
    hops, pk = done_run.traces["hops"], done_run.traces["packets"]
    assert len(hops) == int(pk["hops"].sum())
    counts = hops.groupby("packet").size().reindex(pk["id"], fill_value=0).to_numpy()
    assert np.array_equal(counts, pk["hops"].to_numpy())
    first = hops.groupby("packet").first()
    last = hops.groupby("packet").last()
    A = done_run.summary["n_agents"]
    data = pk.set_index("id")
    delivered = data.index[data["kind"] == "data"]
    # Data packets leave the source node (A + 0) and end at the sink (A + 1).
    assert (first.loc[delivered, "from"] == A).all() and (last.loc[delivered, "to"] == A + 1).all()
    assert (hops["step"].diff().dropna() >= 0).all()


def test_undelivered_packets_say_where_they_were_left() -> None:
    """Env 1.2 with MB-1 never gets past the wall: its packets are left at the source or with
    the agents, and the report lists them."""
    r = desim.run("scenarios/designed/env-1.2.yaml", "mb1", 0, steps=3000)
    pk = r.traces["packets"]
    left = pk[pk["delivered"].isna()]
    assert len(left) == 1000 and left["held_by"].notna().all()
    held = left["held_by"].astype(int)
    A = r.summary["n_agents"]
    assert set(held) <= set(range(A)) | {A}
    per_holder = held.value_counts()
    assert per_holder.get(A, 0) + per_holder.drop(A, errors="ignore").sum() == 1000


def test_files_and_report_section(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from analysis import report

    assert main(["run", "scenarios/designed/env-2.2.yaml", "--steps", "4000", "--trace-hops",
                 "--out", str(tmp_path / "exp" / "runs")]) == 0
    assert main(["run", "scenarios/designed/env-2.2.yaml", "--steps", "4000", "--controller", "mb3",
                 "--out", str(tmp_path / "exp" / "runs")]) == 0
    run_dirs = sorted((tmp_path / "exp" / "runs").iterdir())
    assert all((d / "packets.parquet").is_file() for d in run_dirs)
    assert [(d / "hops.parquet").is_file() for d in run_dirs] == [True, False]
    rep = report(tmp_path / "exp", tmp_path / "rep")
    table = rep.tables["packets"]
    assert set(table["controller"]) == {"mb1", "mb3"}
    frames = [pd.read_parquet(d / "packets.parquet") for d in run_dirs]
    for ctl, frame in zip(["mb1", "mb3"], frames):
        data = frame[frame["kind"] == "data"]
        delay = (data["delivered"] - data["created"]).dropna().to_numpy(float)
        row = table[table["controller"] == ctl].iloc[0]
        assert row["delivered"] == len(delay)
        assert row["delay_median"] == pytest.approx(np.median(delay))
        assert row["delay_p95"] == pytest.approx(np.percentile(delay, 95))
    assert {"delay_cdf_2.2", "hops_2.2", "delivery_2.2"} <= set(rep.figures)
